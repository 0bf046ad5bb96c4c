"""The planner's truncated noise against the same noise clipped at 2 std: per-entry variance,
share of entries on the edge, fitted power-spectrum slope and lag-1 autocorrelation, and the
share of sequences accepted at the first draw (``python docs/bench/truncated_noise.py``)."""
from __future__ import annotations

import numpy as np
import torch

from pets_torch.cem import colored_noise, truncated_colored_noise


def slope(noise: torch.Tensor) -> float:
    """Least-squares slope of log power against log frequency (zero frequency left out)."""
    power = (torch.fft.rfft(noise.transpose(1, 2)).abs() ** 2).mean(dim=(0, 1))
    f = torch.fft.rfftfreq(noise.shape[1])[1:]
    return float(np.polyfit(np.log(f.numpy()), np.log(power[1:].numpy()), 1)[0])


def lag1(noise: torch.Tensor) -> float:
    """Lag-1 autocorrelation along the horizon."""
    return float((noise[:, 1:] * noise[:, :-1]).mean() / noise.var())


def main() -> None:
    cpu = torch.device("cpu")
    print("| horizon | beta | slope raw / truncated / clipped | variance truncated / clipped | "
          "on the edge truncated / clipped | lag-1 raw / truncated | accepted at first draw |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for horizon, beta in ((25, 1e-6), (25, 1.0), (25, 2.0), (25, 3.0), (32, 2.0)):
        g = torch.Generator().manual_seed(0)
        raw = colored_noise(20000, horizon, 1, beta, g, cpu)
        trunc = truncated_colored_noise(20000, horizon, 1, beta, g, cpu)
        clip = raw.clamp(-2, 2)
        edge = lambda n: float((n.abs() >= 2).float().mean())  # noqa: E731
        accepted = float((raw.abs() <= 2).all(dim=1).float().mean())
        print(f"| {horizon} | {beta:g} | {slope(raw):.2f} / {slope(trunc):.2f} / {slope(clip):.2f}"
              f" | {float(trunc.var()):.3f} / {float(clip.var()):.3f} | {edge(trunc):.1%} / "
              f"{edge(clip):.1%} | {lag1(raw):.3f} / {lag1(trunc):.3f} | {accepted:.2f} |")


if __name__ == "__main__":
    main()
