# expect: controller.omega_d: Input should be less than 3.14
controller:
  omega_d: 4
