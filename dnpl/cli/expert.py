"""`dnpl expert`: record expert demonstrations of the parking task as a trace file, or read them from ROS bags."""

from __future__ import annotations

import argparse
import sys

from dnpl.cli.options import Parser, Subcommands, add_option, add_rover_options, command
from dnpl.cli.ros import BAG_TOPIC, remap
from dnpl.engine.options import PERTURBATION_FIELDS, RoverOptions
from dnpl.errors import EXIT_OK, UsageError
from dnpl.optionspec import SEED, Choice, FileName, Integer, Option, OutputName, declared

MAX_DEMONSTRATIONS = 100_000  # ≈ 0.1 s each: a few hours; more is a typo, not a request
DEMONSTRATIONS = Option("-n", "number of successful demonstrations", Integer(1, MAX_DEMONSTRATIONS), "N")
OUTPUT = Option(
    "--output",
    "trace file to write atomically (default and '-': stdout)",
    OutputName(stdout=True),
    "TRACES.csv",
    short="-o",
)
MOTIONS = Option(
    "--motions",
    "7 motions (parking.dnp, default) or Listing 1's 5; with --from-bag every bag must show these (default: the first "
    "bag's)",
    Choice((5, 7)),
    "{5,7}",
)
FROM_BAG = Option(
    "--from-bag",
    "learn from recorded drives instead: ROS bags (.bag, .mcap, a ROS 2 bag folder) of teleoperated parkings, one "
    "demonstration each, cut into motions by the rule of docs/ros.md",
    FileName(),
    "BAG",
)
BAG_TOPICS = Option(
    "--bag-topics",
    "the bags' topic names: rosaria (/RosAria/cmd_vel, /RosAria/pose; default) or dnpl (/cmd_vel, /odom)",
    Choice(("rosaria", "dnpl")),
    "{rosaria,dnpl}",
)
POSE_TOPIC = Option(
    "--pose-topic",
    "measure the motions on this topic (nav_msgs/Odometry, PoseStamped or PoseWithCovarianceStamped) instead of "
    "the odometry, e.g. a motion-capture pose",
    FileName(),
    "/TOPIC",
)
RECORD = Option(
    "--record",
    "what each motion's recorded value is measured on: the ground truth (default, a lab's tracking) or the "
    "rover's own fused estimate (as a robot logs itself)",
    Choice(("truth", "estimate")),
    "{truth,estimate}",
)
RECORD_STATE = Option(
    "--record-state",
    "also record the pose at the start and after every motion (spot's frame, measured as --record says): the trace "
    "file's startX,startY,startTheta,endX,endY,endTheta columns, for a GBN with state nodes",
)
# The expert's world: the perturbations of a run and the reading of the sensor table (not the GBN, estimator or bound).
WORLD_FIELDS = (
    *PERTURBATION_FIELDS,
    "noise_as",
    "sonar",
    "sonar_outliers",
    "sonar_beam",
    "sonar_rays",
    "sonar_incidence",
    "scene",
    "max_sim_time",  # the bound of each attempt: one that drives longer is a failed attempt, the job goes on
)


def register(sub: Subcommands, common: Parser) -> None:
    p = command(
        sub,
        "expert",
        common,
        cmd_expert,
        help="record expert parking demonstrations as traces",
        description="Drive the simulated rover the way a skilled human would (varying choices, later motions "
        "compensating for earlier ones) and record the successful parkings in the trace format of `dnpl learn`.",
        examples=[
            "dnpl expert -n 200 --seed 1 -o parking.traces.csv",
            "dnpl expert -n 200 --seed 1 --motions 5 -o listing1.traces.csv",
            "dnpl expert -n 50 --seed 2 --slip 0.05 -o slippery.traces.csv",
        ],
    )
    add_option(p, DEMONSTRATIONS, "n")
    add_option(p, SEED, "seed", help="seed (default: a fresh one, reported on stderr)")
    add_option(p, OUTPUT, "output")
    add_option(p, MOTIONS, "motions")
    add_option(p, RECORD, "record")
    add_option(p, RECORD_STATE, "record_state", False)
    bags = p.add_argument_group("demonstrations recorded on a robot (ROS bags; docs/ros.md)")
    p.add_argument("--from-bag", dest="from_bag", nargs="+", metavar="BAG", help=FROM_BAG.help)
    p.flags.append("--from-bag")
    add_option(p, BAG_TOPICS, "bag_topics", "rosaria", group=bags)
    add_option(p, POSE_TOPIC, "pose_topic", group=bags)
    add_option(
        p,
        BAG_TOPIC,
        "bag_topic",
        group=bags,
        repeat=True,
        help="rename a topic of the bags: cmd_vel=/NAME or pose=/NAME (by key or default name); repeatable",
    )
    world = [f.name for f, _ in declared(RoverOptions)]
    add_rover_options(
        p, "of the demonstrations' world, as in dnpl run", skip=[n for n in world if n not in WORLD_FIELDS]
    )


def cmd_expert(args: argparse.Namespace) -> int:
    if args.from_bag is not None:
        return from_bags(args)
    if args.n is None:
        raise UsageError(
            "missing -n N (the demonstrations to record), or --from-bag BAG… to learn from recorded drives"
        )
    for flag, given in (
        ("--bag-topics", args.bag_topics != "rosaria"),
        ("--pose-topic", args.pose_topic),
        ("--bag-topic", args.bag_topic),
    ):
        if given:
            raise UsageError(f"{flag}: needs --from-bag BAG…")
    motions = 7 if args.motions is None else args.motions
    record = "truth" if args.record is None else args.record
    from dnpl.engine.binding import perturbation, scene_of, sonar_config
    from dnpl.errors import DnplRuntimeError
    from dnpl.experiments.expert import PLANS, demonstrations
    from dnpl.fileio import atomic_write_text, refuse_clobbering
    from dnpl.gbn.dag_files import format_node_traces
    from dnpl.gbn.nodes import state_layout
    from dnpl.rng import Rng, fresh_seed

    world = RoverOptions(**{name: getattr(args, name) for name in WORLD_FIELDS})  # checked before anything runs
    refuse_clobbering([("-o", args.output)], [])  # the expert reads no file; an unwritable -o fails now, not after
    seed = args.seed if args.seed is not None else fresh_seed()
    if args.seed is None:
        print(f"dnpl: seed={seed}", file=sys.stderr)
    good, failed, timed_out = demonstrations(
        Rng(seed),
        args.n,
        scene_of(world),
        motions=motions,
        noise_as_std=world.noise_as == "std",
        perturbation=perturbation(world),
        record=record,
        sonar=sonar_config(world),
        max_sim_time_s=world.max_sim_time,
    )
    over_time = f" ({timed_out} of them stopped at --max-sim-time {world.max_sim_time:g} s)" if timed_out else ""
    if len(good) < args.n:
        raise DnplRuntimeError(
            f"the expert parked only {len(good)} of {len(good) + failed} times{over_time}; "
            f"{args.n} successful demonstrations were asked for"
        )
    plan = PLANS[motions]
    if args.record_state:
        text = format_node_traces(state_layout(plan), [demo.row() for demo in good])
    else:
        text = format_node_traces(plan, [demo.values for demo in good])
    if args.output:
        atomic_write_text(args.output, text)
    else:
        sys.stdout.write(text)
    print(
        f"dnpl expert: {len(good)} successful demonstrations recorded, {failed} failed attempts left out{over_time}",
        file=sys.stderr,
    )
    return EXIT_OK


def from_bags(args: argparse.Namespace) -> int:
    """`dnpl expert --from-bag BAG…`: each bag's drive cut into motions (`dnpl.ros.segment`), one trace per bag."""
    from dnpl.experiments.expert import PLANS
    from dnpl.fileio import atomic_write_text, refuse_clobbering
    from dnpl.gbn.files import format_traces
    from dnpl.ros.segment import demonstrations

    simulated = [("-n", args.n is not None), ("--seed", args.seed is not None), ("--record", args.record is not None)]
    simulated += [("--record-state", args.record_state)]
    simulated += [
        (opt.flag, getattr(args, f.name) != f.default) for f, opt in declared(RoverOptions) if f.name in WORLD_FIELDS
    ]
    given = [flag for flag, is_given in simulated if is_given]
    if given:
        raise UsageError(
            f"{', '.join(given)}: the demonstrations come from the bags",
            notes=["these options set the simulated expert's runs; --from-bag reads recorded drives"],
        )
    topics = remap(args.bag_topic, "--bag-topic")
    if args.pose_topic is not None:
        if "pose" in topics and topics["pose"] != args.pose_topic:
            raise UsageError(f"--pose-topic {args.pose_topic} and --bag-topic pose={topics['pose']}: give one")
        topics["pose"] = args.pose_topic
    refuse_clobbering([("-o", args.output)], [("the bag", path) for path in args.from_bag])
    plan = None if args.motions is None else PLANS[args.motions]
    nodes, values = demonstrations(args.from_bag, plan, preset=args.bag_topics, remap=topics)
    text = format_traces(nodes, values)
    if args.output:
        atomic_write_text(args.output, text)
    else:
        sys.stdout.write(text)
    print(
        f"dnpl expert: {len(values)} demonstration{'s' if len(values) != 1 else ''} read from "
        f"{len(args.from_bag)} bag{'s' if len(args.from_bag) != 1 else ''}: {', '.join(map(str, nodes))}",
        file=sys.stderr,
    )
    return EXIT_OK
