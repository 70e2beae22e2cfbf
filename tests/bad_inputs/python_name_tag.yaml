# expect: no tags that build objects
x: !!python/name:os.system
