2


   x.jpg   0.0   -0.0   1.0
# not a comment 0 0 1
