#!/usr/bin/env bash
# Sets up PDDLStream itself (caelan/pddlstream, Fast Downward, the pybullet examples' utilities and its own
# Python) in a cache outside this tree, for `etamp bench pddlstream` and the ports in examples/pddlstream_*.
# It follows ../shared/notes/pddlstream.md; nothing of PDDLStream is committed here. A few minutes on 2 cores,
# most of it Fast Downward (a release build with only the plugins PDDLStream's search configurations use).
#
#   bash bench/pddlstream_setup.sh            # into ${XDG_CACHE_HOME:-~/.cache}/etamp/pddlstream
#   ETAMP_PDDLSTREAM_REPOS='/work/.mirror/caelan+{}/repo' bash bench/pddlstream_setup.sh   # from mirrors
#
# ETAMP_PDDLSTREAM_REPOS is where caelan's repositories are cloned from, "{}" standing for the repository's
# name (default https://github.com/caelan/{}.git). Each step is skipped when its result is already there,
# so a cut-off run is resumed by running it again.
set -euo pipefail

CACHE=${ETAMP_PDDLSTREAM_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/etamp/pddlstream}
REPOS=${ETAMP_PDDLSTREAM_REPOS:-https://github.com/caelan/{\}.git}
PYTHON=${PYTHON:-python3.11}
JOBS=${JOBS:-$(nproc)}
# The commits the ports were tried with (ss-pybullet's pinned commit is not in every mirror: its HEAD works).
PDDLSTREAM_COMMIT=2c7d6f5
DOWNWARD_COMMIT=11e98c5
SS_PYBULLET_COMMIT=8e4cb82
MOTION_PLANNERS_COMMIT=8914234

url() { echo "${REPOS//\{\}/$1}"; }
say() { echo "pddlstream-setup: $*" >&2; }

clone() { # clone REPO COMMIT DEST: a checkout of one commit, kept when it is already there
  local repo=$1 commit=$2 dest=$3
  if [[ -e "$dest/.git" ]]; then return; fi
  rm -rf "$dest"
  say "cloning $repo at $commit into $dest"
  git clone -q --no-checkout "$(url "$repo")" "$dest"
  git -C "$dest" -c advice.detachedHead=false checkout -q "$commit"
}

clone_without_missing_blobs() { # as clone, leaving out the files whose blobs the source lacks
  local repo=$1 commit=$2 dest=$3
  if [[ -e "$dest/.git" ]]; then return; fi
  rm -rf "$dest"
  say "cloning $repo at $commit into $dest (sparse: files whose blobs are missing are left out)"
  git clone -q --no-checkout "$(url "$repo")" "$dest"
  local patterns=("/*")
  while read -r _mode type object path; do
    if [[ $type == blob ]] && ! git -C "$dest" cat-file -e "$object" 2>/dev/null; then
      patterns+=("!/$path")
    fi
  done < <(git -C "$dest" ls-tree -r "$commit")
  say "$repo: $((${#patterns[@]} - 1)) file(s) left out for missing blobs"
  # Written by hand rather than with `sparse-checkout set`, which would first try the clone's default branch.
  git -C "$dest" config core.sparseCheckout true
  printf '%s\n' "${patterns[@]}" > "$dest/.git/info/sparse-checkout"
  git -C "$dest" -c advice.detachedHead=false checkout -q "$commit"
}

mkdir -p "$CACHE"
HOME_DIR=$CACHE/pddlstream
clone pddlstream "$PDDLSTREAM_COMMIT" "$HOME_DIR"
clone downward "$DOWNWARD_COMMIT" "$HOME_DIR/downward"
clone_without_missing_blobs ss-pybullet "$SS_PYBULLET_COMMIT" "$HOME_DIR/examples/pybullet/utils"
clone motion-planners "$MOTION_PLANNERS_COMMIT" "$HOME_DIR/examples/pybullet/utils/motion"

# Fast Downward: PDDLStream runs builds/release/bin/downward and imports builds/release/bin/translate.
BUILD=$HOME_DIR/downward/builds/release
if [[ ! -x $BUILD/bin/downward ]]; then
  plugins=(
    PLUGIN_ASTAR PLUGIN_EAGER PLUGIN_EAGER_GREEDY PLUGIN_EAGER_WASTAR PLUGIN_LAZY PLUGIN_LAZY_GREEDY
    PLUGIN_LAZY_WASTAR ENFORCED_HILL_CLIMBING_SEARCH ITERATED_SEARCH
    ADDITIVE_HEURISTIC BLIND_SEARCH_HEURISTIC CONTEXT_ENHANCED_ADDITIVE_HEURISTIC CG_HEURISTIC FF_HEURISTIC
    GOAL_COUNT_HEURISTIC HM_HEURISTIC LANDMARK_CUT_HEURISTIC MAX_HEURISTIC
    ALTERNATION_OPEN_LIST BEST_FIRST_OPEN_LIST EPSILON_GREEDY_OPEN_LIST PARETO_OPEN_LIST
    TIEBREAKING_OPEN_LIST TYPE_BASED_OPEN_LIST
    CONST_EVALUATOR G_EVALUATOR COMBINING_EVALUATOR MAX_EVALUATOR PREF_EVALUATOR WEIGHTED_EVALUATOR
    SUM_EVALUATOR NULL_PRUNING_METHOD
  )
  flags=(-DCMAKE_BUILD_TYPE=Release -DDISABLE_PLUGINS_BY_DEFAULT=YES -DUSE_LP=NO)
  for plugin in "${plugins[@]}"; do flags+=("-DPLUGIN_${plugin}_ENABLED=TRUE"); done
  say "building Fast Downward into $BUILD (a few minutes)"
  mkdir -p "$BUILD"
  (cd "$BUILD" && cmake -G "Unix Makefiles" "${flags[@]}" ../../src > cmake.log && nice make -j"$JOBS" > make.log)
fi

# PDDLStream's own Python: numpy<2 (its code predates numpy 2), scipy and pybullet for the kuka example.
VENV=$CACHE/venv
if [[ ! -x $VENV/bin/python ]]; then
  say "creating $VENV"
  "$PYTHON" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q 'numpy<2' scipy pybullet
  # motion-planners imports collections.Mapping and the like, gone since Python 3.10: the names come back
  # from collections.abc at start-up, without touching their code.
  site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  # (The modules are bound in the comprehension's first clause: site runs a .pth line with exec, whose
  # comprehensions do not see the line's own imports.)
  echo 'import collections, collections.abc; [setattr(c, n, getattr(a, n)) for c, a in [(collections, collections.abc)] for n in a.__all__ if not hasattr(c, n)]' \
    > "$site/etamp_collections_abc.pth"
fi

# The kuka example's visual mesh link_7.obj is among the blobs missing from ss-pybullet's mirror; pybullet's
# own kuka_iiwa link_7 stands in (visual only: the collision meshes are all there).
MESH=$HOME_DIR/examples/pybullet/utils/models/drake/iiwa_description/meshes/visual/link_7.obj
if [[ ! -f $MESH ]]; then
  data=$("$VENV/bin/python" -c 'import pybullet_data; print(pybullet_data.getDataPath())')
  mkdir -p "$(dirname "$MESH")"
  cp "$data/kuka_iiwa/meshes/link_7.obj" "$MESH"
fi

say "done: ETAMP_PDDLSTREAM_HOME=$HOME_DIR ETAMP_PDDLSTREAM_PYTHON=$VENV/bin/python"
