"""`vioquad bench --only`: a part is chosen by its own module name, not by the package's."""

from vioquad_drake.bench.suite import selected_parts


def test_only_matches_the_parts_own_name():
    assert selected_parts(["vio"]) == ["vioquad_drake.bench.vio"]
    assert selected_parts(["cam"]) == ["vioquad_drake.bench.cameras",
                                       "vioquad_drake.bench.campaign"]
    assert selected_parts(["bench"]) == []
    assert len(selected_parts()) == 10
