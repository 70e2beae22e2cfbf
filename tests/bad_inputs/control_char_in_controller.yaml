# expect: controllers.0: Input should be 'dobc', 'pid', 'lqr' or 'lqi' (got 'dobc\r')
name: x
controllers: ["dobc\r"]
