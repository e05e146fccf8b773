env:
  init:
    p_upright: 0.5
    p_left: 0.5
    p_right: 0.5
