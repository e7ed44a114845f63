2
img00.jpg 0 0 1
img01.jpg 0.5 0 0.8
