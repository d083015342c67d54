"""Residual RL with stable-baselines3 (the ``rl`` extra): training and evaluation.

Nothing here is imported by ``import etsc_gym``: these modules import torch.
"""
