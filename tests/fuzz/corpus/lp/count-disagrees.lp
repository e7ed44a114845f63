47
a.jpg 0 0 1
b.jpg 0.3 0 0.9
c.jpg 0 0.3 0.9
d.jpg 1e-3 -2e-1 5