from legiq_torch.observe.design import StudyDesign
from legiq_torch.observe.observer_model import ObserverModel
from legiq_torch.observe.power import power_analysis
from support_observe import tiny_study


def test_the_power_analysis_counts_the_studies_whose_interval_excludes_zero():
    study, design = tiny_study(), StudyDesign(per_group=2, pauses=2)
    power = power_analysis(study, design, ObserverModel(), sizes=(4, 8), replicates=3, draws=100, seed=1)
    assert power["sizes"] == [4, 8] and power["target_power"] == 0.8
    for row in power["effects"]:
        assert len(row["power"]) == 2 and all(p in (0, 1 / 3, 2 / 3, 1) for p in row["power"])
        assert row["needed"] in (None, 4, 8)
        assert row["needed"] is None or row["power"][power["sizes"].index(row["needed"])] >= 0.8
    assert power_analysis(study, design, ObserverModel(), sizes=(4, 8), replicates=3, draws=100, seed=1) == power


def test_a_perfect_observer_detects_what_the_stimuli_hold():
    # noise 0, beta 50: the goal answer is the posterior's argmax. In the tiny study the modified
    # agent's late episodes run straight down the side of their goal (1 0 3 6, 1 2 5 8) while the
    # original's second late one (1 4 5 8) passes the centre, where the goals tie: a real difference.
    study, design = tiny_study(), StudyDesign(per_group=2, pauses=2)
    perfect = ObserverModel(rationality=50.0, spread=0.0, noise=0.0)
    power = power_analysis(study, design, perfect, sizes=(12,), replicates=2, draws=200)
    late = next(r for r in power["effects"] if r["effect"] == "goal accuracy, late, modified - original")
    assert late["effect_at_largest"] > 0.1 and late["power"] == [1.0]
