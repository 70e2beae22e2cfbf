# expect: controllers.0: Input should be 'dobc', 'pid' or 'lqr'
controllers: [mpc]
