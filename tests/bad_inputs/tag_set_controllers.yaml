# expect: controllers: the tag !!set builds no plain data
name: x
controllers: !!set {dobc: null, pid: null}
