# expect: seeds: seeds must be a non-empty list of non-negative integers below 2^63
name: big
seeds: [3, 9223372036854775808]
