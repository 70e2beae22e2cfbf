# expect: no tags that build objects
x: !!python/object/apply:os.system ['echo hi']
