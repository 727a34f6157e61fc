"""`--rig=labgrid:...`: a place by name or by its tags, and what a bad one is told."""

import pytest

from rig import RigError
from rig.targets.labgrid import Place, parse


def test_a_name_asks_for_that_place_and_tags_for_any_place_with_them():
    assert parse("labgrid:uno-1").filters == {"name": "uno-1"}
    assert parse("labgrid:uno-1").wanted == "place uno-1"
    tagged = parse("labgrid:board=r3,whoami=0x68")
    assert tagged.filters == {"board": "r3", "whoami": "0x68"}
    assert tagged.wanted == "a place tagged board=r3, whoami=0x68"


@pytest.mark.parametrize("spec, said", [
    ("labgrid:", "--rig 'labgrid:': name a place, labgrid:PLACE, or its tags, "
                 "labgrid:TAG=VALUE,..."),
    ("labgrid:Board=r3", "--rig 'labgrid:Board=r3': 'Board=r3' is no TAG=VALUE (a tag is lower "
                         "case letters, digits and _, starting with a letter, as labgrid's)"),
    ("labgrid:board=r3,whoami=", "--rig 'labgrid:board=r3,whoami=': 'whoami=' is no TAG=VALUE"),
])
def test_a_bad_spec_is_one_sentence(spec, said):
    with pytest.raises(RigError) as refused:
        parse(spec)
    assert str(refused.value).startswith(said) and "\n" not in str(refused.value)


def test_a_negative_wait_is_refused():
    with pytest.raises(RigError, match=r"^--rig-wait -1: give the seconds to wait"):
        Place("labgrid:uno-1", wait_s=-1)
