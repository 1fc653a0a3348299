# Model: MLP actor and critic, 2 hidden layers of 64 with tanh.
defaults:
  - base_model
  - _self_

name: mlp
hidden: 64
layers: 2
activation: tanh
