"""A deliberately small estimator for fast tests: proves the trainer only relies on the
``model(img1, img2, iters) -> [flow_1 .. flow_iters]`` contract, not on RAFT."""

import torch
from torch import nn


class TinyFlowNet(nn.Module):
    def __init__(self, width: int = 32):
        super().__init__()
        layers, channels = [], 6
        for dilation in (1, 2, 4):  # receptive field radius 7 px: covers the test shifts
            layers += [
                nn.Conv2d(channels, width, 3, padding=dilation, dilation=dilation),
                nn.ReLU(),
            ]
            channels = width
        self.encoder = nn.Sequential(*layers)
        self.update = nn.Sequential(
            nn.Conv2d(width + 2, width, 3, padding=1), nn.ReLU(), nn.Conv2d(width, 2, 3, padding=1)
        )

    def forward(self, img1, img2, iters: int = 4):
        features = self.encoder(torch.cat([img1, img2], dim=1))
        flow = features.new_zeros(features.shape[0], 2, *features.shape[2:])
        predictions = []
        for _ in range(iters):
            flow = flow + self.update(torch.cat([features, flow], dim=1))
            predictions.append(flow)
        return predictions


def tiny_flow_net(width: int = 32) -> TinyFlowNet:
    torch.manual_seed(0)
    return TinyFlowNet(width)
