# expect: controllers.0: Input should be 'dobc', 'pid', 'lqr' or 'lqi'
controllers: [mpc]
