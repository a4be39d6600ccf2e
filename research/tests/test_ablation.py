from research.ablation import main


def test_ablation_names_the_options_that_changed_its_numbers(tmp_path):
    argv = ["--only", "Q0 = 0", "--seeds", "1", "--episodes", "2", "--eval-episodes", "2"]
    assert main([*argv, "--workers", "1", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "ablation_selected.md").read_text()
    first = md.splitlines()[0]
    assert "--seeds 1 --only 'Q0 = 0' --episodes 2 --eval-episodes 2`" in first
    assert md.count("| Q0 = 0 | ") == 1
