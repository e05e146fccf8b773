env:
  representation: implicit
