# profile=paper: the paper's training budget (hours on 2 cores).
train:
  episodes: 200
