reward:
  scales:
    r_hlod: 25
