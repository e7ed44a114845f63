3
img 1.jpg 0.1 0.2 0.97

img 2.jpg  -0.5 0.5 0.7  
img3.jpg 0 0 2
