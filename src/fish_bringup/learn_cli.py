"""`fish learn TASK --steps N -o DIR`: train a learned pilot (see fish_learn.train)."""

from fish_bringup.errors import fail
from fish_dynamics_sim.errors import SimError
from fish_msgs_py.robot import RobotError, load_robot
from fish_pilot.errors import PilotError


def main(args):
    """Run ``fish learn``; returns the exit code."""
    try:
        from fish_learn.envs import check_task

        check_task(args.task)
        if args.steps < 1 or args.envs < 1 or args.eval_episodes < 0:
            raise PilotError(
                f'--steps and --envs must be >= 1 and --eval-episodes >= 0, received '
                f'{args.steps}, {args.envs} and {args.eval_episodes}'
            )
        robot = load_robot(args.robot)
        from fish_learn.train import train

        card = train(
            args.task,
            args.steps,
            args.output,
            seed=args.seed,
            n_envs=args.envs,
            robot=robot,
            progress=not args.quiet,
            eval_episodes=args.eval_episodes,
        )
    except ImportError as exc:
        return fail(
            f"fish learn needs the learn extra ({exc.name} is missing): pip install -e '.[learn]'"
        )
    except (PilotError, SimError, RobotError) as exc:
        return fail(str(exc))
    rate = card['final_success_rate']
    print(
        f'{card["task"]}: {card["steps"]} steps in {card["wall_time_s"]:.0f} s'
        + ('' if rate is None else f', final success rate {100 * rate:.0f} %')
        + f' ({card["final_evaluation"]["episodes"]} seeded episodes)' * (rate is not None)
    )
    for name in ('policy.npz', 'card.json', 'curve.csv', 'learning_curve.png'):
        print(f'{args.output}/{name}')
    return 0
