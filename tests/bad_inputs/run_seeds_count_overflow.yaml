# expect: seeds: disturbance.seed 9223372036854775806 + 5 seeds passes the largest seed 2^63 - 1
name: big
disturbance: {seed: 9223372036854775806}
seeds: 5
