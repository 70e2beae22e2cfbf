"""The smallest plug-in: hold the design model's hover thrust, no torques (docs/plugins.md).

It does not track anything -- it shows the interface and times the harness's own overhead
(experiments/benchmark.py, ``plugin_harness_us_per_step``)::

    dobc run experiments/plugins/trivial.yaml --allow-plugins
"""


class HoverThrust:
    def __init__(self, scale: float = 1.0):
        self.scale = scale

    def reset(self, ctx):
        self.thrust = self.scale * ctx.mass * ctx.g  # [N]

    def step(self, obs):
        return (self.thrust, 0.0, 0.0, 0.0)
