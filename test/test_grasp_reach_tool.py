"""`tools/grasp_reach.py`: the faces of a lone box the arm can take over the source area."""
import importlib.util
import json
from pathlib import Path

_spec = importlib.util.spec_from_file_location(
    "grasp_reach", Path(__file__).resolve().parents[1] / "tools" / "grasp_reach.py")
grasp_reach = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(grasp_reach)


def test_grasp_reach__every_top_in_reach_no_face_looking_away_from_the_arm(tmp_path, capsys):
    out = tmp_path / "reach.json"
    grasp_reach.main(["--grid", "2", "2", "--out", str(out)])
    faces = json.loads(out.read_text())["faces"]
    assert set(faces) == {"+x", "-x", "+y", "-y", "+z"} and all(row["places"] == 4 for row in faces.values())
    assert faces["+z"]["taken"] == 4
    assert faces["-y"]["taken"] == 0 and "no IK for the pick pose" in faces["-y"]["reasons"]
    assert "+z: 4 of 4 places" in capsys.readouterr().out
