# expect: empty file
# nothing here
