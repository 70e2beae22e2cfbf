# expect: controllers.0: none of dobc, pid, lqr, lqi, and no plug-in entry {plugin: 'file.py:Class', name: ...} of that name; did you mean 'dobc'? (got 'dobc\r')
name: x
controllers: ["dobc\r"]
