# expect: name: the tag !!binary builds no plain data
name: !!binary aGVsbG8=
