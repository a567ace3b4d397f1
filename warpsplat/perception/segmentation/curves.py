"""Training curves of a segmentation run as a PNG: loss (train, val) and validation mIoU per epoch."""

from __future__ import annotations

from pathlib import Path

from ...viz import plt, save_figure


def plot_curves(history: list[dict], path) -> Path:
    """``history`` rows have ``epoch``, ``train_loss``, ``val_loss``, ``val_mean_iou``."""
    epochs = [r["epoch"] for r in history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    a.plot(epochs, [r["train_loss"] for r in history], label="train")
    a.plot(epochs, [r["val_loss"] for r in history], label="validation")
    a.set_xlabel("epoch")
    a.set_ylabel("loss (0.2 CE + 0.4 Dice + 0.4 focal)")
    a.legend()
    b.plot(epochs, [100 * r["val_mean_iou"] for r in history], color="C2")
    b.set_xlabel("epoch")
    b.set_ylabel("validation mIoU (%)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, Path(path))
