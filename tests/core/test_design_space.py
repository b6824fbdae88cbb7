"""DesignSpace: validity, sampling, mutation and encoding, for any shape."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from morphbench import EMPTY, H_ACT, RIGID, SOFT, V_ACT, DesignSpace, InvalidDesignError
from morphbench.design import SAMPLE_WEIGHTS, DesignSet, actuator_count

BIPED = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
shapes = st.tuples(st.integers(1, 10), st.integers(1, 10))


@st.composite
def grids(draw: st.DrawFn) -> np.ndarray:
    shape = draw(shapes)
    return draw(arrays(np.int64, shape, elements=st.integers(0, 4)))


def test_the_biped_is_valid_and_encodes_row_major_from_the_top() -> None:
    space = DesignSpace()
    assert space.validate(BIPED) is None
    assert space.encode(BIPED) == "3333333333330333303333033"
    assert space.decode("3333333333330333303333033").tolist() == BIPED.tolist()


@pytest.mark.parametrize(
    ("design", "message"),
    [
        (np.zeros((4, 5), dtype=int), "shape (4, 5), expected (5, 5)"),
        (np.full((5, 5), np.nan), "NaN at row 0, column 0"),
        (BIPED.astype(float), "dtype float64"),
        (np.where(BIPED == 3, 7, 0), "value 7 at row 0, column 0"),
        (np.where(BIPED == 3, -1, 0), "value -1"),
        (np.zeros((5, 5), dtype=int), "no voxels"),
        (np.array([[3, 0, 3, 0, 0]] + [[0] * 5] * 4), "disconnected"),
        (np.array([[3, 0, 0, 0, 0], [0, 3, 0, 0, 0]] + [[0] * 5] * 3), "disconnected"),
        (np.full((5, 5), SOFT), "no actuator"),
        ([["a"] * 5] * 5, "not a numeric array"),
    ],
)
def test_validate_names_the_first_violation(design: object, message: str) -> None:
    problem = DesignSpace().validate(np.asarray(design, dtype=object) if isinstance(design, list) else design)
    assert problem is not None and message in problem


def test_check_raises_with_the_violation() -> None:
    with pytest.raises(InvalidDesignError, match="no actuator"):
        DesignSpace().check(np.full((5, 5), RIGID))


def test_diagonal_neighbours_are_not_connected_but_edge_neighbours_are() -> None:
    space = DesignSpace((2, 2))
    assert space.validate(np.array([[H_ACT, EMPTY], [EMPTY, V_ACT]])) is not None
    assert space.validate(np.array([[H_ACT, SOFT], [EMPTY, V_ACT]])) is None


@settings(max_examples=200, deadline=None)
@given(grids())
def test_validate_agrees_with_a_flood_fill(grid: np.ndarray) -> None:
    space = DesignSpace(grid.shape)
    filled = {(int(r), int(c)) for r, c in np.argwhere(grid != EMPTY)}
    reached: set[tuple[int, int]] = set()
    if filled:
        frontier = [min(filled)]
        while frontier:
            cell = frontier.pop()
            if cell in reached or cell not in filled:
                continue
            reached.add(cell)
            r, c = cell
            frontier += [(r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)]
    expected = bool(filled) and reached == filled and actuator_count(grid) > 0
    assert space.is_valid(grid) == expected


@settings(max_examples=100, deadline=None)
@given(grids())
def test_encode_then_decode_is_the_identity(grid: np.ndarray) -> None:
    space = DesignSpace(grid.shape)
    text = space.encode(grid)
    assert len(text) == grid.size and set(text) <= set("01234")
    assert np.array_equal(space.decode(text), grid)


@settings(max_examples=30, deadline=None)
@given(shapes, st.integers(0, 2**32 - 1))
def test_samples_are_valid_for_any_shape(shape: tuple[int, int], seed: int) -> None:
    space = DesignSpace(shape)
    if shape == (1, 1):
        designs = space.sample(np.random.default_rng(seed), 3)
        assert all(d[0, 0] in (H_ACT, V_ACT) for d in designs)
    designs = space.sample(np.random.default_rng(seed), 5)
    assert designs.shape == (5, *shape)
    assert all(space.is_valid(d) for d in designs)


def test_sampling_follows_evolution_gyms_weights() -> None:
    space = DesignSpace((10, 10))
    designs = space.sample(np.random.default_rng(0), 400)
    shares = np.bincount(designs.ravel(), minlength=5) / designs.size
    # Validity filtering shifts the shares a little towards filled cells; raw weights give 43 % empty.
    raw = np.asarray(SAMPLE_WEIGHTS) / sum(SAMPLE_WEIGHTS)
    assert abs(raw[EMPTY] - 0.4286) < 1e-3
    assert 0.30 < shares[EMPTY] < 0.45
    assert np.allclose(shares[1:], shares[1:].mean(), atol=0.02)


def test_sampling_is_deterministic_under_a_seed() -> None:
    space = DesignSpace()
    first = space.sample(np.random.default_rng(7), 10)
    again = space.sample(np.random.default_rng(7), 10)
    assert np.array_equal(first, again)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_mutation_gives_a_valid_new_child(seed: int) -> None:
    space = DesignSpace()
    rng = np.random.default_rng(seed)
    parent = space.sample(rng, 1)[0]
    exclude = {space.encode(d) for d in space.sample(rng, 20)}
    child = space.mutate(parent, rng, 0.1, exclude=exclude)
    if child is not None:
        assert space.is_valid(child)
        assert space.encode(child) != space.encode(parent)
        assert space.encode(child) not in exclude


def test_mutation_rate_is_the_per_cell_redraw_probability() -> None:
    space = DesignSpace((10, 10))
    rng = np.random.default_rng(1)
    parent = space.sample(rng, 1)[0]
    changed = []
    for _ in range(300):
        child = space.mutate(parent, rng, 0.1, tries=1)
        if child is not None:
            changed.append((child != parent).mean())
    # A redraw keeps the material with probability about 0.2 to 0.43, so about 6 to 8 % of cells change.
    assert 0.04 < np.mean(changed) < 0.10


def test_mutation_gives_up_after_its_tries() -> None:
    space = DesignSpace((1, 1))
    assert space.mutate(np.array([[H_ACT]]), np.random.default_rng(0), 1.0, exclude={"4"}) is None


@pytest.mark.parametrize(("text", "message"), [("123", "3 digits, expected 25"), ("9" * 25, "'9' at position 0"), ("a" * 25, "'a'")])
def test_decode_refuses_bad_text(text: str, message: str) -> None:
    with pytest.raises(InvalidDesignError, match=message):
        DesignSpace().decode(text)


def test_shapes_must_be_positive() -> None:
    with pytest.raises(ValueError, match="two positive integers"):
        DesignSpace((0, 5))


def test_a_design_set_knows_its_designs_by_their_encoding_and_copies_grow_on_their_own() -> None:
    space = DesignSpace()
    seen = DesignSet(space, [BIPED])
    other = space.sample(np.random.default_rng(0), 1)[0]
    assert BIPED in seen and BIPED.astype(np.int8) in seen and other not in seen and len(seen) == 1
    assert seen.add(other) and not seen.add(other.copy()) and len(seen) == 2
    batch = seen.copy()
    batch.add(space.mutate(other, np.random.default_rng(1), 0.5, exclude=batch.codes))
    assert len(batch) == 3 and len(seen) == 2
    assert seen.codes == {space.encode(BIPED), space.encode(other)}
