import numpy as np

from legiq_torch.observe.app import make_app
from legiq_torch.observe.design import StudyDesign
from legiq_torch.observe.observer_model import ObserverModel, participant_rng
from legiq_torch.observe.power import SimulatedStudies
from legiq_torch.observe.server import served
from legiq_torch.observe.simulated import simulate_study
from support_observe import stored_study

ANSWER = ("number", "trial", "step", "stimulus", "goal", "confidence", "mode", "mode_confidence")


def test_simulated_observers_through_http_answer_as_the_in_process_simulation_does(tmp_path):
    storage = stored_study(tmp_path / "s.db", per_group=2, pauses=2)
    model = ObserverModel(rationality=1.5, spread=0.5, noise=0.2)
    with served(make_app(storage)) as url:  # a real uvicorn on 127.0.0.1
        assert simulate_study(url, storage.study(), model, participants=3, seed=5) == 3 * 16
    over_http = [{k: row[k] for k in ANSWER} for row in storage.answer_rows()]
    simulated = SimulatedStudies(storage.study(), StudyDesign(**storage.design()), model)
    in_process = []
    for k in range(3):  # the same per-participant streams, in joining order
        in_process += [{k2: row[k2] for k2 in ANSWER} for row in simulated.rows_of(k, participant_rng(5, k))]
    assert over_http == in_process
    assert np.mean([row["goal"] == 0 for row in over_http]) not in (0.0, 1.0)
