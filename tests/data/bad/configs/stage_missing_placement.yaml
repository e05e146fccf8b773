curriculum:
  stages:
    - {name: s1}
