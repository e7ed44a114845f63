2
img0.png 0 0 1
img1.png 0.5 0 0.866
