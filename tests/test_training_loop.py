"""The shared training loop resumes the states that the segmentation and depth loops wrote before it
(their own layouts), and refuses a state of other settings naming them."""

import dataclasses

import pytest
import torch
from seg_helpers import tiny_model_kwargs

from warpsplat.checkpoint import save_atomic
from warpsplat.perception.depth_training import DepthRecipe, TrainSettings
from warpsplat.perception.segmentation.data import SplitImages
from warpsplat.perception.segmentation.train import SegmentationRecipe, TrainConfig
from warpsplat.perception.training import STATE_FILE, Budget, TrainingLoop


def _changed(model: torch.nn.Module) -> dict:
    """Weights other than ``model``'s: what a saved state holds."""
    return {k: (v + 1.0 if v.is_floating_point() else v).clone() for k, v in model.state_dict().items()}


def test_a_segmentation_state_of_the_earlier_loop_resumes(tmp_path):
    cfg = TrainConfig(**tiny_model_kwargs("manet"), epochs=3, batch_size=2, accumulation=1, augment=False,
                      warmup_epochs=1)
    split = SplitImages(torch.zeros(4, 32, 32, 3, dtype=torch.uint8), torch.zeros(4, 32, 32, dtype=torch.uint8))
    recipe = SegmentationRecipe(cfg, torch.device("cpu"), split, split, tmp_path, {}, "")
    saved = _changed(recipe.model.net.network)
    legacy = {"format": "warpsplat.SegmentationTraining", "version": 1, "config": cfg.to_dict(), "epoch": 1,
              "group": 1, "step": 3, "loss_sum": 0.5, "frames_seen": 2, "history": [{"epoch": 1}],
              "best": {"epoch": 1, "val_mean_iou": 0.25}, "seconds": 9.0, "model": saved,
              "optimizer": recipe.optimizer.state_dict(), "scheduler": recipe.scheduler.state_dict(),
              "rng": torch.get_rng_state(), "cuda_rng": None}
    save_atomic(legacy, tmp_path / STATE_FILE)
    loop = TrainingLoop(tmp_path, recipe, "cpu", progress=False)
    loop.resume()
    assert loop.step == 3 and loop.seconds == 9.0 and recipe.best["val_mean_iou"] == 0.25 and recipe.frames_seen == 2
    for k, v in saved.items():
        assert torch.equal(recipe.model.net.network.state_dict()[k], v), k
    # the same state with other settings is refused, naming them
    other = SegmentationRecipe(dataclasses.replace(cfg, lr=1e-3, augment=not cfg.augment,
                                                   loss=dataclasses.replace(cfg.loss, ce_weight=0.5)),
                               torch.device("cpu"), split, split, tmp_path, {}, "")
    with pytest.raises(ValueError, match=f"{STATE_FILE}: holds a run with other settings: ") as refused:
        TrainingLoop(tmp_path, other, "cpu", progress=False).resume()
    # the options of train-seg, each once, with what the state has and what was asked now
    assert (f"augmentation (--no-augment) {cfg.augment!r} (now {not cfg.augment!r}); "
            f"--ce-weight {cfg.loss.ce_weight!r} (now 0.5); --lr {cfg.lr!r} (now 0.001); use the same") in str(refused.value)


class _Frames(torch.utils.data.Dataset):
    def __len__(self):
        return 4

    def __getitem__(self, k):
        return {"x": torch.full((3,), float(k))}


def test_a_depth_state_of_the_earlier_loop_resumes(tmp_path):
    settings = TrainSettings(steps=10, batch_size=2, crop=None, num_workers=0)
    model = torch.nn.Linear(3, 1)
    recipe = DepthRecipe(model, _Frames(), lambda m, b, g, amp: m(b["x"]).mean(), settings, "cpu")
    saved = _changed(model)
    legacy = {"model": saved, "optimizer": recipe.optimizer.state_dict(), "scheduler": recipe.scheduler.state_dict(),
              "scaler": torch.amp.GradScaler("cuda", enabled=False).state_dict(),
              "generator": torch.Generator().manual_seed(5).get_state(), "step": 4, "losses": [(4, 0.5)],
              "seconds": 2.0, "settings": {**settings.as_dict(), "max_minutes": 1.0}}
    save_atomic(legacy, tmp_path / STATE_FILE)
    loop = TrainingLoop(tmp_path, recipe, "cpu", progress=False)
    loop.resume()
    assert loop.step == 4 and recipe.losses == [(4, 0.5)]
    assert torch.equal(recipe.generator.get_state(), legacy["generator"])
    assert all(torch.equal(model.state_dict()[k], v) for k, v in saved.items())
    assert loop.run() and loop.step == 10  # and it trains on to the end


def test_the_step_losses_are_read_back_in_batches_and_logged_in_step_order(tmp_path):
    """No host read a step: the loop reads its losses back every LOSS_READ_STEPS steps and at the end
    (one ``tolist`` for them all), and the recipe logs every step, in order, with its own loss."""
    from warpsplat.benchmarking import counting_host_reads
    from warpsplat.constants import LOSS_READ_STEPS

    steps = 2 * LOSS_READ_STEPS + 5
    settings = TrainSettings(steps=steps, batch_size=2, crop=None, num_workers=0)
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 1)
    seen = []

    def loss_fn(m, batch, generator, amp):
        loss = (m(batch["x"]) - 1.0).square().mean()
        seen.append(loss.detach().clone())  # this step's loss, read after the run
        return loss

    recipe = DepthRecipe(model, _Frames(), loss_fn, settings, "cpu")
    loop = TrainingLoop(tmp_path, recipe, "cpu", progress=False)
    with counting_host_reads() as reads:
        assert loop.run()
    assert reads["read_losses"] == 3 and reads["run"] == 0  # after steps 20 and 40, and the last (45); none a step
    assert [s for s, _ in recipe.losses] == list(range(1, steps + 1))
    assert [loss for _, loss in recipe.losses] == pytest.approx([float(v) for v in seen], rel=1e-6)


def test_timed_saves_and_a_budget_stop_keep_every_step_logged(tmp_path):
    """A save read back the losses first (the state holds every step's log); the time budget stops
    the loop before a step that would end past it, and the steps made are all logged."""
    settings = TrainSettings(steps=50, batch_size=2, crop=None, num_workers=0)
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 1)
    recipe = DepthRecipe(model, _Frames(), lambda m, b, g, amp: m(b["x"]).square().mean(), settings, "cpu")
    saved_logs = []
    loop = TrainingLoop(tmp_path, recipe, "cpu", Budget(checkpoint_minutes=0.0), progress=False)
    original_save = loop.save
    loop.save = lambda: (saved_logs.append(list(recipe.losses)), original_save())  # what each save holds
    loop.budget = Budget(checkpoint_minutes=0.0, stop_after=7)
    assert not loop.run() and loop.step == 7
    # a timed save before each step after the first, and the last one: each holds the steps made so far
    assert [len(logs) for logs in saved_logs] == [1, 2, 3, 4, 5, 6, 7]
    assert [s for s, _ in recipe.losses] == list(range(1, 8))
    # a budget already spent after min_steps: three steps, all logged, then the stop
    loop2 = TrainingLoop(tmp_path / "b", DepthRecipe(torch.nn.Linear(3, 1), _Frames(),
                                                     lambda m, b, g, amp: m(b["x"]).mean(), settings, "cpu"),
                         "cpu", Budget(max_minutes=1e-9, min_steps=3), progress=False)
    assert not loop2.run() and loop2.step == 3
    assert [s for s, _ in loop2.recipe.losses] == [1, 2, 3]
