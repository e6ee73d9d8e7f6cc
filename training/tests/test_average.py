import torch

from training import average, export, models


def checkpoint(path, seed):
    torch.manual_seed(seed)
    state = models.build_model({"arch": "raft_small"}).state_dict()
    torch.save({"model": state, "step": 7}, path)
    return state


def test_the_mean_of_two_checkpoints_is_their_elementwise_mean(tmp_path):
    a = checkpoint(tmp_path / "a.pt", 1)
    b = checkpoint(tmp_path / "b.pt", 2)
    out = tmp_path / "mean.pt"
    assert average.main([str(out), str(tmp_path / "a.pt"), str(tmp_path / "b.pt")]) == 0
    mean = models.load_training_checkpoint(out)
    assert set(mean) == set(a)
    floats = [name for name, value in a.items() if value.is_floating_point()]
    assert floats
    for name in floats:
        want = ((a[name].double() + b[name].double()) / 2).float()
        assert torch.equal(mean[name], want), name
    for name, value in a.items():
        if not value.is_floating_point():
            assert torch.equal(mean[name], value), name
    # The result is a checkpoint the exporter reads.
    assert export.main([str(out), "-o", str(tmp_path / "mean.safetensors")]) == 0


def test_weighted_shares_are_normalised(tmp_path):
    a = checkpoint(tmp_path / "a.pt", 1)
    b = checkpoint(tmp_path / "b.pt", 2)
    out = tmp_path / "w.pt"
    args = [str(out), str(tmp_path / "a.pt"), str(tmp_path / "b.pt"), "--weights", "3,1"]
    assert average.main(args) == 0
    mean = models.load_training_checkpoint(out)
    name = next(n for n, v in a.items() if v.is_floating_point())
    want = (0.75 * a[name].double() + 0.25 * b[name].double()).float()
    assert torch.equal(mean[name], want)
    assert average.main(args[:3] + ["--weights", "1"]) == 2
    assert average.main(args[:3] + ["--weights", "1,-1"]) == 2


def test_checkpoints_of_other_tensors_are_refused(tmp_path, capsys):
    checkpoint(tmp_path / "a.pt", 1)
    state = checkpoint(tmp_path / "b.pt", 2)
    state.pop(next(iter(state)))
    torch.save({"model": state}, tmp_path / "b.pt")
    assert (
        average.main([str(tmp_path / "m.pt"), str(tmp_path / "a.pt"), str(tmp_path / "b.pt")]) == 2
    )
    assert "other tensors" in capsys.readouterr().err
    assert average.main([str(tmp_path / "m.pt"), str(tmp_path / "a.pt")]) == 2
    assert not (tmp_path / "m.pt").exists()
