# expect: controllers.0: Input should be 'dobc', 'pid' or 'lqr' (got 'dobc\r')
name: x
controllers: ["dobc\r"]
