"""AMGA: the archive-based micro genetic algorithm, as a pymoo algorithm.

Tiwari, Koch, Fadel & Deb (2008), "AMGA: an archive-based micro genetic algorithm for
multi-objective optimization"; Tiwari, Fadel & Deb (2011), "AMGA2". The paper this project
reproduces (Lei et al. 2022) uses it at the system level of collaborative optimisation
(docs/method.md, section 6).

One generation:

1. Parent population (``micro_pop`` individuals, 4 x n_obj by default) drawn from the archive:
   whole ranks of the feasibility-first non-dominated sorting are pooled until the pool holds at
   least ``micro_pop`` solutions; from the pool the objective extremes come first, then the most
   diverse (diversity = sum over objectives of the product of the normalised gaps to the two
   neighbours in that objective).
2. Variation: DE/rand/1/bin (target = a parent, base and difference vectors drawn from the whole
   archive, CR 0.1, F 0.5) or SBX on a binary tournament of the parents; then polynomial mutation
   (eta 15), applied with a probability that grows with the rank of the parent, so that worse
   solutions are perturbed more.
3. Archive update: archive + offspring sorted by feasibility-first non-dominated ranks; whole
   ranks are kept while they fit, the last one is truncated by repeatedly removing one of the two
   closest solutions (the one nearer to its other neighbours), never an objective extreme.

Usage::

    from pymoo.optimize import minimize
    res = minimize(problem, AMGA(archive_size=100), ("n_eval", 5000), seed=1)
    res.F, res.X  # the archive's feasible non-dominated set

The archive is ``algorithm.solution_archive`` (``self.archive`` belongs to pymoo); ``res.pop``
is the final archive too.
"""

from __future__ import annotations

import copy

import numpy as np
from pymoo.core.algorithm import Algorithm
from pymoo.core.crossover import Crossover
from pymoo.core.duplicate import (
    DefaultDuplicateElimination,
    DuplicateElimination,
    NoDuplicateElimination,
)
from pymoo.core.initialization import Initialization
from pymoo.core.mutation import Mutation
from pymoo.core.population import Population
from pymoo.core.repair import NoRepair, Repair
from pymoo.core.sampling import Sampling
from pymoo.operators.crossover.binx import mut_binomial
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.repair.bounds_repair import repair_random_init
from pymoo.operators.sampling.rnd import FloatRandomSampling
from pymoo.termination.max_eval import MaximumFunctionCallTermination
from pymoo.util.display.multi import MultiObjectiveOutput
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from scipy.spatial.distance import cdist

VARIATIONS = ("de", "sbx")

# pymoo's DefaultDuplicateElimination threshold on the distance between decision vectors.
DUPLICATE_DISTANCE = 1e-16

# Attempts at producing offspring that are not duplicates before giving up (pymoo's Mating
# uses the same bound).
_MAX_MATING_ATTEMPTS = 100


# ---------------------------------------------------------------------------------------------
# Ranking, diversity and truncation (pure functions on arrays)
# ---------------------------------------------------------------------------------------------


def feasibility_first_ranks(F: np.ndarray, CV: np.ndarray) -> np.ndarray:
    """Rank of each solution under feasibility-first domination (0 = best).

    A feasible solution beats an infeasible one; two infeasible ones compare by constraint
    violation; two feasible ones by Pareto dominance. Feasible solutions therefore take the
    ranks of the non-dominated sorting of their objectives, and infeasible ones follow, one rank
    per distinct violation in increasing order.

    F: objectives, shape (n, n_obj). CV: total constraint violation, shape (n,), 0 = feasible.
    """
    F = np.asarray(F, dtype=float)
    CV = np.asarray(CV, dtype=float).reshape(-1)
    ranks = np.zeros(len(F), dtype=int)
    feasible = CV <= 0.0
    n_feasible_ranks = 0
    if np.any(feasible):
        _, feasible_ranks = NonDominatedSorting().do(F[feasible], return_rank=True)
        ranks[feasible] = feasible_ranks
        n_feasible_ranks = int(feasible_ranks.max()) + 1
    if np.any(~feasible):
        _, violation_order = np.unique(CV[~feasible], return_inverse=True)
        ranks[~feasible] = n_feasible_ranks + violation_order.reshape(-1)
    return ranks


def _extreme_mask(F: np.ndarray) -> np.ndarray:
    """True for the solutions holding the minimum or maximum of some objective."""
    mask = np.zeros(len(F), dtype=bool)
    if len(F) == 0:
        return mask
    mask[np.argmin(F, axis=0)] = True
    mask[np.argmax(F, axis=0)] = True
    return mask


def diversity(F: np.ndarray) -> np.ndarray:
    """AMGA's diversity of each solution of a set, larger = more isolated.

    For each objective the set is sorted and each inner solution gets the product of its gaps to
    the previous and next solution, normalised by the objective's range; the products are summed
    over objectives. The extremes of every objective get infinity, so they always come first.
    """
    F = np.asarray(F, dtype=float)
    n, n_obj = F.shape
    result = np.zeros(n)
    if n <= 2:
        return np.full(n, np.inf)
    for m in range(n_obj):
        order = np.argsort(F[:, m], kind="stable")
        values = F[order, m]
        span = values[-1] - values[0]
        if span <= 0.0:
            continue
        gaps = np.diff(values) / span
        result[order[1:-1]] += gaps[:-1] * gaps[1:]
    result[_extreme_mask(F)] = np.inf
    return result


def nearest_neighbour_truncation(F: np.ndarray, n_keep: int) -> np.ndarray:
    """Indices of ``n_keep`` solutions of a front kept by nearest-neighbour removal.

    Objectives are normalised by their range on the front. Repeatedly the closest pair is found
    and one of the two is removed: the one whose distance to its nearest other neighbour is
    smaller (the one in the more crowded place). Objective extremes are never removed while
    other solutions remain.
    """
    F = np.asarray(F, dtype=float)
    n = len(F)
    if n_keep >= n:
        return np.arange(n)
    if n_keep <= 0:
        return np.arange(0)
    span = F.max(axis=0) - F.min(axis=0)
    span[span <= 0.0] = 1.0
    Fn = (F - F.min(axis=0)) / span
    dist = np.sqrt(((Fn[:, None, :] - Fn[None, :, :]) ** 2).sum(axis=2))
    np.fill_diagonal(dist, np.inf)
    protected = _extreme_mask(F)
    if protected.sum() > n_keep:
        # More extremes than room (tiny archives, many objectives): protect none and
        # truncate all by the same rule.
        protected[:] = False
    alive = np.ones(n, dtype=bool)
    pair_dist = dist.copy()
    # A pair of two protected solutions can never be split: take it out of the search.
    pair_dist[np.ix_(protected, protected)] = np.inf
    for _ in range(n - n_keep):
        flat = np.argmin(pair_dist)
        i, j = np.unravel_index(flat, pair_dist.shape)
        if not np.isfinite(pair_dist[i, j]):
            # Only protected solutions left: drop among them by the same rule.
            pair_dist = dist.copy()
            pair_dist[~alive, :] = np.inf
            pair_dist[:, ~alive] = np.inf
            protected[:] = False
            flat = np.argmin(pair_dist)
            i, j = np.unravel_index(flat, pair_dist.shape)
        if protected[i]:
            removed = j
        elif protected[j]:
            removed = i
        else:
            others = alive.copy()
            others[[i, j]] = False
            next_i = dist[i, others].min() if others.any() else np.inf
            next_j = dist[j, others].min() if others.any() else np.inf
            removed = i if next_i < next_j else j
        alive[removed] = False
        pair_dist[removed, :] = np.inf
        pair_dist[:, removed] = np.inf
    return np.flatnonzero(alive)


def select_by_rank(ranks: np.ndarray, F: np.ndarray, n_select: int) -> np.ndarray:
    """Indices of the ``n_select`` best solutions: whole ranks, then a truncated last rank."""
    n = len(ranks)
    if n_select >= n:
        return np.arange(n)
    chosen: list[np.ndarray] = []
    n_chosen = 0
    for rank in np.unique(ranks):
        members = np.flatnonzero(ranks == rank)
        if n_chosen + len(members) <= n_select:
            chosen.append(members)
            n_chosen += len(members)
        else:
            kept = nearest_neighbour_truncation(F[members], n_select - n_chosen)
            chosen.append(members[kept])
            n_chosen = n_select
        if n_chosen == n_select:
            break
    return np.concatenate(chosen)


# ---------------------------------------------------------------------------------------------
# The algorithm
# ---------------------------------------------------------------------------------------------


class AMGA(Algorithm):
    """Archive-based micro genetic algorithm (Tiwari et al. 2008, AMGA2 2011) for pymoo.

    Parameters
    ----------
    archive_size : int
        Size of the archive of best and most diverse solutions: the number of solutions wanted.
    micro_pop : int or None
        Size of the working (parent and offspring) population; None gives 4 x n_obj.
    initial_pop_size : int
        Number of solutions sampled and evaluated before the first generation.
    variation : "de" or "sbx"
        DE/rand/1/bin with ``de_cr`` and ``de_f``, or ``crossover`` on a binary tournament.
    de_cr, de_f : float
        Crossover rate and scale factor of DE/rand/1/bin (AMGA2: 0.1 and 0.5).
    crossover : Crossover
        Used when ``variation="sbx"``; must produce two offspring from two parents.
    mutation : Mutation
        Applied to every offspring after variation, with a per-variable probability that grows
        with the archive rank of the parent: ``p + (1 - p) * rank / (archive size - 1)``, where
        ``p`` is the operator's own per-variable probability (1 / n_var unless set), so
        offspring of worse solutions are perturbed more (AMGA2).
    sampling : Sampling
        Initial sampling.
    eliminate_duplicates : bool or DuplicateElimination
        Reject offspring identical to each other or to an archive member (True: pymoo's
        default rule, distance between decision vectors <= 1e-16).
    repair : Repair or None
        Applied to offspring before evaluation.
    """

    def __init__(
        self,
        archive_size: int = 100,
        micro_pop: int | None = None,
        initial_pop_size: int = 100,
        variation: str = "de",
        de_cr: float = 0.1,
        de_f: float = 0.5,
        crossover: Crossover = SBX(eta=15, prob=0.9),
        mutation: Mutation = PM(eta=15, prob=1.0),
        sampling: Sampling = FloatRandomSampling(),
        eliminate_duplicates: bool | DuplicateElimination = True,
        repair: Repair | None = None,
        output=MultiObjectiveOutput(),
        **kwargs,
    ):
        super().__init__(output=output, **kwargs)
        if int(archive_size) < 2:
            raise ValueError(f"AMGA archive_size must be at least 2, got {archive_size}")
        if micro_pop is not None and int(micro_pop) < 2:
            raise ValueError(f"AMGA micro_pop must be at least 2, got {micro_pop}")
        if int(initial_pop_size) < 1:
            raise ValueError(f"AMGA initial_pop_size must be at least 1, got {initial_pop_size}")
        if variation not in VARIATIONS:
            raise ValueError(f"AMGA variation must be one of {VARIATIONS}, got {variation!r}")
        if not 0.0 <= de_cr <= 1.0:
            raise ValueError(f"AMGA de_cr must be in [0, 1], got {de_cr}")
        if not de_f > 0.0:
            raise ValueError(f"AMGA de_f must be positive, got {de_f}")

        self.archive_size = int(archive_size)
        self.micro_pop_requested = micro_pop
        self.micro_pop: int | None = None  # resolved in _setup, once n_obj is known
        self.initial_pop_size = int(initial_pop_size)
        self.variation = variation
        self.de_cr = float(de_cr)
        self.de_f = float(de_f)
        self.crossover = crossover
        self.mutation = mutation
        # True: pymoo's default rule, evaluated on the cached archive arrays; None: off;
        # or any pymoo DuplicateElimination.
        if isinstance(eliminate_duplicates, bool):
            self.eliminate_duplicates = True if eliminate_duplicates else None
        else:
            self.eliminate_duplicates = eliminate_duplicates
        initial_elimination = {True: DefaultDuplicateElimination(), None: NoDuplicateElimination()}
        initial_eliminate = initial_elimination.get(self.eliminate_duplicates, eliminate_duplicates)
        self.repair = repair if repair is not None else NoRepair()
        self.initialization = Initialization(
            sampling, repair=self.repair, eliminate_duplicates=initial_eliminate
        )
        # The external archive (pymoo's own `self.archive` is something else).
        self.solution_archive: Population | None = None
        # Its arrays, cached after every update: Population.get walks every Individual and
        # would otherwise dominate the run time.
        self._archive_X = self._archive_F = self._archive_CV = self._archive_rank = None

    # -- pymoo hooks ---------------------------------------------------------------------------

    def _setup(self, problem, **kwargs):
        if problem.n_obj < 1:
            raise ValueError("AMGA needs a problem with at least one objective")
        requested = self.micro_pop_requested
        self.micro_pop = int(requested) if requested is not None else 4 * problem.n_obj

    def _initialize_infill(self):
        n_initial = self._within_budget(self.initial_pop_size)
        return self.initialization.do(
            self.problem, n_initial, algorithm=self, random_state=self.random_state
        )

    def _initialize_advance(self, infills=None, **kwargs):
        self.solution_archive = Population.empty()
        n_obj = self.problem.n_obj
        self._archive_X = np.empty((0, self.problem.n_var))
        self._archive_F, self._archive_CV = np.empty((0, n_obj)), np.empty(0)
        self._update_archive(infills)

    def _infill(self):
        n_offspring = self._within_budget(self.micro_pop)
        if n_offspring <= 0:
            self.termination.force_termination = True
            return None
        offspring = Population.empty()
        for _ in range(_MAX_MATING_ATTEMPTS):
            candidates = self._make_offspring()
            kept = self._not_duplicates(candidates, offspring)
            offspring = Population.merge(offspring, candidates[kept])
            if len(offspring) >= n_offspring:
                break
        if len(offspring) == 0:
            self.termination.force_termination = True
            return None
        return offspring[:n_offspring]

    def _advance(self, infills=None, **kwargs):
        if infills is not None:
            self._update_archive(infills)

    def _set_optimum(self):
        archive = self.solution_archive
        feasible = self._archive_CV <= 0.0
        if np.any(feasible):
            self.opt = archive[(self._archive_rank == 0) & feasible]
        else:
            self.opt = archive[[int(np.argmin(self._archive_CV))]]

    # -- the AMGA steps ------------------------------------------------------------------------

    def _within_budget(self, n_wanted: int) -> int:
        """Cap a batch at the evaluations left, so runs compare at exactly equal budgets."""
        termination = self.termination
        if isinstance(termination, MaximumFunctionCallTermination):
            left = termination.n_max_evals - self.evaluator.n_eval
            if np.isfinite(left):
                return int(max(0, min(n_wanted, left)))
        return n_wanted

    def _update_archive(self, offspring: Population) -> None:
        merged = Population.merge(self.solution_archive, offspring)
        X_new, F_new, CV_new = offspring.get("X", "F", "CV")
        X = np.vstack([self._archive_X, X_new.astype(float)])
        F = np.vstack([self._archive_F, F_new])
        CV = np.concatenate([self._archive_CV, CV_new.reshape(-1)])
        ranks = feasibility_first_ranks(F, CV)
        keep = select_by_rank(ranks, F, self.archive_size)
        archive = merged[keep]
        # Whole ranks are kept but for the last, so the merged ranks stay valid.
        archive.set("rank", ranks[keep])
        self.solution_archive = archive
        self._archive_X, self._archive_F = X[keep], F[keep]
        self._archive_CV, self._archive_rank = CV[keep], ranks[keep]
        # res.pop is the archive
        self.pop = archive

    def _not_duplicates(self, candidates: Population, accepted: Population) -> np.ndarray:
        """Indices of the candidates that duplicate neither the archive nor each other."""
        if self.eliminate_duplicates is None:
            return np.arange(len(candidates))
        if self.eliminate_duplicates is not True:
            _, kept, _ = self.eliminate_duplicates.do(
                candidates, self.solution_archive, accepted, return_indices=True
            )
            return np.asarray(kept, dtype=int)
        # pymoo's default rule (Euclidean distance in X below 1e-16), on the cached arrays.
        X = candidates.get("X").astype(float)
        others = [self._archive_X] + ([accepted.get("X").astype(float)] if len(accepted) else [])
        duplicate = np.any(cdist(X, np.vstack(others)) <= DUPLICATE_DISTANCE, axis=1)
        within = cdist(X, X)
        within[np.tril_indices(len(X))] = np.inf  # a candidate counts against earlier ones only
        duplicate |= np.any(within <= DUPLICATE_DISTANCE, axis=0)
        return np.flatnonzero(~duplicate)

    def _parent_indices(self) -> np.ndarray:
        """Archive indices of the parent population: whole ranks, extremes, most diverse."""
        ranks = self._archive_rank
        n_parents = min(self.micro_pop, len(ranks))
        pool_parts: list[np.ndarray] = []
        n_pooled = 0
        for rank in np.unique(ranks):
            members = np.flatnonzero(ranks == rank)
            pool_parts.append(members)
            n_pooled += len(members)
            if n_pooled >= n_parents:
                break
        pool = np.concatenate(pool_parts)
        if len(pool) == n_parents:
            return pool
        pool_diversity = diversity(self._archive_F[pool])
        # Largest diversity first (extremes are infinite); ties broken at random so that
        # the choice among equally isolated solutions is not biased by archive order.
        tie_break = self.random_state.random(len(pool))
        order = np.lexsort((tie_break, -pool_diversity))
        return pool[order[:n_parents]]

    def _make_offspring(self) -> Population:
        """One batch of offspring: variation, rank-based mutation, repair."""
        archive = self.solution_archive
        ranks = self._archive_rank
        parents = self._parent_indices()
        if self.variation == "de":
            X = self._de_rand_1_bin(parents)
            offspring = Population.new("X", X)
            offspring_rank = ranks[parents]
        else:
            matings = self._binary_tournament(parents, n_matings=(len(parents) + 1) // 2)
            offspring = self.crossover.do(
                self.problem, archive, matings, random_state=self.random_state
            )
            # SBX returns the first child of every mating, then the second.
            offspring_rank = np.tile(ranks[matings].min(axis=1), self.crossover.n_offsprings)
        offspring = self._rank_based_mutation(offspring, offspring_rank)
        return self.repair.do(self.problem, offspring, random_state=self.random_state)

    def _de_rand_1_bin(self, targets: np.ndarray) -> np.ndarray:
        """DE/rand/1/bin: target = a parent; base and difference vectors from the archive."""
        rng = self.random_state
        X_archive = self._archive_X
        n_archive = len(X_archive)
        X_target = X_archive[targets]
        n_offspring, n_var = X_target.shape
        donors = np.empty_like(X_target)
        for k, target in enumerate(targets):
            others = np.delete(np.arange(n_archive), target)
            if len(others) == 0:
                others = np.arange(n_archive)
            # Fewer than three other archive members only happens with a tiny initial sample.
            r1, r2, r3 = rng.choice(others, size=3, replace=len(others) < 3)
            donors[k] = X_archive[r1] + self.de_f * (X_archive[r2] - X_archive[r3])
        if self.problem.has_bounds():
            donors = repair_random_init(
                donors, X_target, self.problem.xl, self.problem.xu, random_state=rng
            )
        crossed = mut_binomial(n_offspring, n_var, self.de_cr, at_least_once=True, random_state=rng)
        trial = X_target.copy()
        trial[crossed] = donors[crossed]
        return trial

    def _binary_tournament(self, parents: np.ndarray, n_matings: int) -> np.ndarray:
        """Pairs of archive indices, each the winner of a tournament among the parents.

        Lower rank wins; on equal rank the larger diversity (within the parents) wins.
        """
        rng = self.random_state
        ranks = self._archive_rank[parents]
        parent_diversity = diversity(self._archive_F[parents])
        a = rng.integers(len(parents), size=(n_matings, 2))
        b = rng.integers(len(parents), size=(n_matings, 2))
        a_wins = (ranks[a] < ranks[b]) | (
            (ranks[a] == ranks[b]) & (parent_diversity[a] >= parent_diversity[b])
        )
        return parents[np.where(a_wins, a, b)]

    def _rank_based_mutation(self, offspring: Population, parent_rank: np.ndarray) -> Population:
        """Mutate with a per-variable probability growing with the parent's archive rank.

        As in AMGA2: p = p_best + (1 - p_best) * rank / (archive size - 1), where p_best is the
        mutation operator's own per-variable probability (pymoo: 1 / n_var by default).
        """
        p_best = float(self.mutation.get_prob_var(self.problem))
        denominator = max(1, len(self._archive_rank) - 1)
        X = offspring.get("X").astype(float)
        for rank in np.unique(parent_rank):
            members = np.flatnonzero(parent_rank == rank)
            operator = copy.copy(self.mutation)
            operator.prob_var = min(1.0, p_best + (1.0 - p_best) * rank / denominator)
            mutated = operator.do(self.problem, offspring[members], random_state=self.random_state)
            X[members] = mutated.get("X")
        return Population.new("X", X)
