# expect: each controller at most once
controllers: [dobc, pid, dobc]
