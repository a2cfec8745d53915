"""next_stage: a stage whose needs are not committed yet lets a stage that needs nothing pending
run first; without pending commits the order is the study's."""
from concurrent.futures import Future

from viscoarm.report.reproduce import next_stage
from viscoarm.report.stages import STAGES

BY_ID = {st.id: st for st in STAGES}


def _done():
    f = Future()
    f.set_result(None)
    return f


def test_every_commit_made_the_study_order_is_kept():
    todo = list(STAGES)
    records, pending = {}, {}
    order = []
    while todo:
        st = next_stage(todo, records, pending)
        todo.remove(st)
        records[st.id] = {}
        order.append(st.id)
    assert order == [st.id for st in STAGES]


def test_a_stage_waiting_for_a_commit_lets_an_independent_one_go_first():
    todo = [BY_ID[s] for s in ("c_sweep", "feedforward", "hand_path", "operator",
                               "generalisation")]
    records = {"viscoelasticity": {}, "training": {}}
    pending = {"training": Future()}                   # training's files still being written
    assert next_stage(todo, records, pending).id == "operator"
    pending["training"] = _done()                      # written: the study's order again
    assert next_stage(todo, records, pending).id == "c_sweep"


def test_a_need_that_has_not_run_is_not_ready_and_the_first_stage_waits():
    todo = [BY_ID["c_sweep"], BY_ID["feedforward"]]
    records = {"training": {}}
    pending = {"training": Future()}
    # nothing can run without waiting: the first stage of the study's order, which will wait
    assert next_stage(todo, records, pending).id == "c_sweep"
    todo = [BY_ID["feedforward"], BY_ID["operator"]]       # c_sweep has not run
    assert next_stage(todo, {"training": {}}, {}).id == "operator"


def test_drawing_stages_move_to_just_after_their_needs():
    from viscoarm.report.reproduce import DRAWING_STAGES, drawing_first
    order = [st.id for st in drawing_first(list(STAGES))]
    assert sorted(order) == sorted(st.id for st in STAGES)          # the same stages
    assert DRAWING_STAGES == ("animation",)
    assert order.index("animation") == order.index("feedforward") + 1
    for i, sid in enumerate(order):                                 # each after its needs
        assert all(order.index(n) < i for n in BY_ID[sid].needs), sid
    others = [s for s in order if s not in DRAWING_STAGES]
    assert others == [st.id for st in STAGES if st.id not in DRAWING_STAGES]
    # a selection without the stage's needs (``only``): it goes first, where next_stage sees it
    assert [st.id for st in drawing_first([BY_ID["animation"], BY_ID["operator"]])] == \
        ["animation", "operator"]
