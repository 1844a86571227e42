"""The exact sets of obstacles with a bounded position uncertainty (position_uncertainty = r, a box of
translations): parsing, the union of all translations, and a certificate that covers every one."""

from fractions import Fraction

import numpy as np
import pytest

from uavcert import load_scenario
from uavcert.errors import ScenarioError
from uavcert.geometry import ConvexPolygon, points_in_polygon
from uavcert.model import FitOptions
from uavcert.options import VerifyOptions
from uavcert.pipeline import verify
from uavcert.scenario import dump_scenario_toml, scenario_from_dict
from uavcert.scenario import load_scenario as load
from uavcert.sets import exact_obstacle_sets

SQUARE = [[1.5, 3.5], [4.5, 3.5], [4.5, 6.5], [1.5, 6.5]]


def one_obstacle(r):
    d = load_scenario("forest3").to_dict()
    d["name"] = "one"
    d["domain"] = {"x": [-10.0, 10.0], "y": [-10.0, 20.0], "psi": [-1.3, 1.3]}
    d["initial_set"] = {"x": [-6.0, -4.0], "y": [-8.0, -6.0], "psi": [-0.1, 0.1]}
    d["obstacles"] = [{"vertices": SQUARE, "position_uncertainty": r}]
    return scenario_from_dict(d)


def test_key_is_parsed_round_trips_and_is_validated(tmp_path):
    s = one_obstacle(0.75)
    assert s.obstacles[0].position_uncertainty == 0.75
    f = tmp_path / "u.toml"
    f.write_text(dump_scenario_toml(s))
    assert load(f) == s
    d = s.to_dict()
    d["obstacles"][0]["position_uncertainty"] = -1.0
    with pytest.raises(ScenarioError, match="obstacles\\[0\\].position_uncertainty: must be >= 0"):
        scenario_from_dict(d)
    # The square is 5.5 m right of the initial set's x edge and 9.5 m above it: r = 6 reaches it.
    d["obstacles"][0]["position_uncertainty"] = 10.0
    with pytest.raises(ScenarioError, match="within its position uncertainty"):
        scenario_from_dict(d)


def test_exact_unsafe_set_is_the_union_of_all_translations():
    r = 0.5
    s = one_obstacle(r)
    c, h = s.domain.center, s.domain.half_width
    ex = exact_obstacle_sets(s, c, h, 0)

    def inside(x, y):
        z = [(Fraction(x) - Fraction(float(c[0]))) / Fraction(float(h[0])),
             (Fraction(y) - Fraction(float(c[1]))) / Fraction(float(h[1])), Fraction(0)]
        return all(g.evaluate(z) >= 0 for g in ex["unsafe"])  # exact rational arithmetic

    # The corners of the square moved by (+-r, +-r) lie in the set; a point r + 0.01 out does not.
    assert inside(4.5 + r, 6.5 + r) and inside(1.5 - r, 3.5 - r)
    assert not inside(4.5 + r + 0.01, 5.0)
    # Brute force against translated polygons (floats): random points in translated copies are inside.
    rng = np.random.default_rng(0)
    poly = ConvexPolygon.from_vertices(SQUARE)
    for _ in range(20):
        d = rng.uniform(-r, r, 2)
        p = rng.uniform([1.5 - r, 3.5 - r], [4.5 + r, 6.5 + r], size=(200, 2))
        p = p[points_in_polygon(p - d, poly)]
        assert all(inside(x, y) for x, y in p[:20])


@pytest.mark.slow
def test_certificate_covers_every_translation():
    s = one_obstacle(1.0)
    v = verify(s, VerifyOptions.paper(fit=FitOptions(samples=4000), check_samples=2000, volume_samples=20000,
                                 true_loop_samples=300, safe_set_samples=0))
    assert v.verified, v.reasons
    rng = np.random.default_rng(1)
    poly = ConvexPolygon.from_vertices(SQUARE)
    pts = []
    for _ in range(50):
        d = rng.uniform(-1.0, 1.0, 2)
        cand = np.column_stack([rng.uniform(0.5, 5.5, 400), rng.uniform(2.5, 7.5, 400), rng.uniform(-1.3, 1.3, 400)])
        pts.append(cand[points_in_polygon(cand[:, :2] - d, poly)])
    pts = np.concatenate(pts)
    assert len(pts) > 1000 and np.all(v.barrier_max(pts) > 0)
    assert "translated" in v.true_loop.note and v.true_loop.collisions == 0
