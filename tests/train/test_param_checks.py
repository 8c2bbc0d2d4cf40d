"""make_train and make_train_batch refuse params that do not fit their spec:
per-joint and per-action lengths, dtypes and scalars when traced (under
jit, vmap and the engine's lowering too), finite values when called
outside a trace, and keys whose batch differs from the params'."""

import contextlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import assert_same, batch, build, tiny

from dmarl_jax.engine import execute, plan as plan_mod, sharding
from dmarl_jax.train import make_train, make_train_batch
from dmarl_jax.train.spec import check_params


def problem():
    """(spec, params) of the tiny planar arm: J = 3 joints, A = 5 actions."""
    spec, p = build(tiny())
    assert (spec.env.n_joints, spec.env.n_actions) == (3, 5)
    return spec, p


@contextlib.contextmanager
def refused(message: str):
    """Expects a ValueError whose message is ``message`` (JAX appends a note
    on its own lines to errors raised while tracing under jit)."""
    with pytest.raises(ValueError) as e:
        yield
    assert str(e.value).splitlines()[0] == message


def with_env(p, **fields):
    return p._replace(env=p.env._replace(**fields))


def with_robot(p, **fields):
    return with_env(p, robot=p.env.robot._replace(**fields))


def with_agent(p, **fields):
    return p._replace(agent=p.agent._replace(**fields))


@pytest.mark.parametrize("n", [2, 4])
def test_robot_link_lengths_of_another_length_are_refused(n):
    spec, p = problem()
    a = jnp.asarray([8.625, 8.625, 6.125, 1.0][:n], jnp.float32)
    bad = with_robot(p, a=a)
    with refused(f"params.env.robot.a has shape ({n},), the spec needs (3,) (one per joint, spec.env.n_joints = 3)"):
        jax.jit(make_train(spec))(jax.random.key(0), bad)
    keys, pb = batch(bad, 4)
    with refused(
        f"params.env.robot.a has shape (4, {n}), the spec needs (4, 3) "
        f"(a leading batch axis of 4 runs, then one per joint, spec.env.n_joints = 3)"
    ):
        jax.jit(make_train_batch(spec))(keys, pb)
    # Under vmap the one-run function sees one run's shapes.
    with refused(f"params.env.robot.a has shape ({n},), the spec needs (3,) (one per joint, spec.env.n_joints = 3)"):
        jax.vmap(make_train(spec))(keys, pb)


@pytest.mark.parametrize("n", [3, 6])
def test_increments_of_another_count_than_the_actions_are_refused(n):
    spec, p = problem()
    bad = with_env(p, increments=jnp.arange(n, dtype=jnp.float32) - 1.0)
    with refused(
        f"params.env.increments has shape ({n},), the spec needs (5,) (one per action, spec.env.n_actions = 5)"
    ):
        jax.jit(make_train(spec))(jax.random.key(0), bad)


def test_a_vector_where_a_scalar_hyperparameter_belongs_is_refused():
    spec, p = problem()
    keys, pb = batch(p, 3)
    # alpha [3, 1]: one value per run, with a stray trailing axis.
    bad = with_agent(pb, alpha=jnp.full((3, 1), 0.1, jnp.float32))
    with refused(
        "params.agent.alpha has shape (3, 1), the spec needs (3,) (a leading batch axis of 3 runs, then a scalar)"
    ):
        jax.jit(make_train_batch(spec))(keys, bad)


@pytest.mark.parametrize(
    "field,value,got,need",
    [
        # Observations bin a joint over [lower, upper] in the limits' dtype:
        # float16 limits bin (and so run) differently from the same values in float32.
        ("robot.lower", lambda r: r.lower.astype(jnp.float16), "float16", "float32"),
        ("robot.upper", lambda r: r.upper.astype(jnp.bfloat16), "bfloat16", "float32"),
        # The rotated kinematics combine the flags with ~ and &: bitwise on
        # integers (a wrap flag of 2 reads as clipped there, as wrapped elsewhere),
        # a TypeError on floats.
        ("robot.wrap", lambda r: r.wrap.astype(jnp.int32), "int32", "bool"),
        ("robot.prismatic", lambda r: r.prismatic.astype(jnp.float32), "float32", "bool"),
    ],
    ids=["float16_lower", "bfloat16_upper", "int32_wrap", "float32_prismatic"],
)
def test_leaves_of_another_dtype_are_refused(field, value, got, need):
    spec, p = problem()
    bad = with_robot(p, **{field.split(".")[1]: value(p.env.robot)})
    with refused(f"params.env.{field} has dtype {got}, the spec needs {need}"):
        jax.jit(make_train(spec))(jax.random.key(0), bad)


def test_params_of_another_structure_are_refused():
    spec, p = problem()
    as_dict = with_env(p, reward=p.env.reward._asdict())
    with refused("params.env.reward must be of type RewardParams (as dmarl_jax.config.params builds it), got dict"):
        jax.jit(make_train(spec))(jax.random.key(0), as_dict)


def test_an_integer_hyperparameter_is_refused():
    spec, p = problem()
    with refused("params.agent.gamma has dtype int32, the spec needs float32"):
        jax.jit(make_train(spec))(jax.random.key(0), with_agent(p, gamma=jnp.int32(1)))


def test_float64_and_python_floats_are_cast_to_float32_as_jax_casts_inputs():
    """With 64-bit mode off (the default), JAX casts float64 arrays and
    Python floats to float32 on the way in: the check accepts them and the
    numbers are those of the float32 params, bit for bit."""
    spec, p = problem()
    p64 = jax.tree.map(lambda x: np.asarray(x, np.float64) if x.dtype == jnp.float32 else np.asarray(x), p)
    floats = with_agent(p, **{f: float(v) for f, v in p.agent._asdict().items()})
    check_params(spec, p64)
    check_params(spec, floats)
    train = jax.jit(make_train(spec))
    ref = train(jax.random.key(0), p)
    assert_same(train(jax.random.key(0), p64), ref)
    assert_same(train(jax.random.key(0), floats), ref)


def test_non_finite_values_are_refused_outside_a_trace():
    """Values are concrete only outside a trace: a direct call checks them
    (and runs nothing), as does check_params on the params before a jit."""
    spec, p = problem()
    nan_alpha = with_agent(p, alpha=jnp.float32(np.nan))
    with refused("params.agent.alpha must be finite, got nan"):
        make_train(spec)(jax.random.key(0), nan_alpha)
    with refused("params.agent.alpha must be finite, got nan"):
        check_params(spec, nan_alpha)
    keys, pb = batch(p, 3)
    inf_goal = with_env(pb, goal_q_high=pb.env.goal_q_high.at[1, 2].set(np.inf))
    with refused("params.env.goal_q_high must be finite, got inf in run 1"):
        make_train_batch(spec)(keys, inf_goal)


def test_keys_and_params_of_other_batch_sizes_are_refused():
    spec, p = problem()
    keys, pb = batch(p, 4)
    fn = jax.jit(make_train_batch(spec))
    three = jax.tree.map(lambda x: x[:3], pb)
    with refused("params.env.robot.theta has batch size 3, the keys have batch size 4"):
        fn(keys, three)
    # One leaf of another batch than the others is named.
    odd = with_agent(pb, epsilon=jnp.full((5,), 0.2, jnp.float32))
    with refused("params.agent.epsilon has batch size 5, the keys have batch size 4"):
        fn(keys, odd)
    with refused(
        "keys have shape (4,), the call needs one key, shape () "
        "(jax.random.key; raw key data has one more trailing axis)"
    ):
        make_train(spec)(keys, p)


def test_the_engine_s_lowering_checks_the_shapes_it_traces():
    """The engine lowers make_train_batch inside its own jit from abstract,
    sharded params: the check sees tracers and refuses a wrong shape there."""
    cfg = tiny({"experiment.restarts": 2})
    group = plan_mod.plan([cfg], chunk_runs=2).groups[0]
    mesh = sharding.batch_mesh(1)
    bad = with_robot(group.params, a=np.asarray(group.params.env.robot.a)[:, :2])
    group_bad = plan_mod.Group(**{**group.__dict__, "params": bad})
    with refused(
        "params.env.robot.a has shape (2, 2), the spec needs (2, 3) "
        "(a leading batch axis of 2 runs, then one per joint, spec.env.n_joints = 3)"
    ):
        execute.compile_group(group_bad, mesh, 2)
