# A person's SAC-GRU is pre-trained across persons: each pre-training episode on a freshly drawn person of
# person=population's ranges around the identified strength and threshold, with their sensing delays and noise
# (docs/sim_to_real.md "What robust pre-training and fine-tuning buy"). controller.train.person=null: on the
# fitted model alone; controller.train.person=self: the oracle (a simulated session only).
train:
  person: population
