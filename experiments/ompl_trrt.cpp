// ompl_trrt.cpp: OMPL's geometric T-RRT (ompl::geometric::TRRT) on a 2-D grid cost map.
//
// The driver behind experiments/_ompl.py, which compiles it on demand (see there for what is
// compared and the caveats). Usage:
//
//     ompl_trrt DIR
//
// DIR/problem.txt   "key value" lines (units: metres, seconds, cost units):
//                   rows cols x0 y0 resolution sx sy gx gy n_runs seed range goal_bias max_cost
//                   c_max_on_states init_temperature temp_change_factor frontier_threshold
//                   frontier_node_ratio time_limit simplify shortcut_steps perturb_steps
//                   perturb_step cost_weight; the value "default" leaves an OMPL parameter at
//                   OMPL's default.
// DIR/cost.f64      rows * cols float64, little-endian, row-major (row = y index, col = x index),
//                   inf in lethal cells.
// DIR/results.jsonl written: one JSON object per run (OMPL prints its log on stdout/stderr, so
//                   the results go to a file).
//
// Exit status 0 on success; otherwise a message on stderr and status 2 (bad input) or 3 (OMPL
// threw).
//
// A point (x, y) lies in cell row = floor((y - y0) / res), col = floor((x - x0) / res); outside
// the grid is invalid. Segments are checked exactly on the grid, as torchprox's
// torchprox.planning.trrt.Segments.max_cost (same arithmetic, same order).

#include <ompl/base/MotionValidator.h>
#include <ompl/base/PlannerData.h>
#include <ompl/base/StateValidityChecker.h>
#include <ompl/base/objectives/MechanicalWorkOptimizationObjective.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/rrt/TRRT.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace ob = ompl::base;
namespace og = ompl::geometric;

static_assert(sizeof(double) == 8, "cost.f64 holds IEEE-754 float64");

namespace
{
constexpr double kInf = std::numeric_limits<double>::infinity();

/// The cost map: one float64 per cell, and the exact segment test.
struct CostGrid
{
    int rows = 0, cols = 0;
    double x0 = 0.0, y0 = 0.0, res = 1.0;
    std::vector<double> cost;  // rows * cols, row-major

    /// Cost of the cell containing (x, y) metres; inf outside the grid (torchprox's Segments.at).
    double at(double x, double y) const
    {
        const double col = std::floor((x - x0) / res);
        const double row = std::floor((y - y0) / res);
        if (!(row >= 0.0 && row < rows && col >= 0.0 && col < cols))  // also false for NaN
            return kInf;
        return cost[static_cast<std::size_t>(row) * cols + static_cast<std::size_t>(col)];
    }

    /// Parameters t in (0, 1), sorted, with 0 and 1, where p -> q crosses a grid line
    /// x = x0 + k res or y = y0 + k res.
    void crossings(double px, double py, double qx, double qy, std::vector<double> &ts) const
    {
        ts.clear();
        ts.push_back(0.0);
        ts.push_back(1.0);
        const double as[2] = {px, py}, bs[2] = {qx, qy}, os[2] = {x0, y0};
        for (int axis = 0; axis < 2; ++axis)
        {
            const double a = as[axis], b = bs[axis], o = os[axis];
            if (b == a)
                continue;
            const double lo = a < b ? a : b, hi = a < b ? b : a;
            const long long k0 = static_cast<long long>(std::ceil((lo - o) / res));
            const long long k1 = static_cast<long long>(std::floor((hi - o) / res));
            for (long long k = k0; k <= k1; ++k)
            {
                const double t = (o + static_cast<double>(k) * res - a) / (b - a);
                if (0.0 < t && t < 1.0)
                    ts.push_back(t);
            }
        }
        std::sort(ts.begin(), ts.end());
    }

    /// Max cost over every cell the segment p -> q passes through (inf if it leaves the grid or
    /// touches a lethal cell): both end cells, and the cell of the midpoint between each pair of
    /// consecutive grid-line crossings. Mirrors torchprox.planning.trrt.Segments.max_cost.
    double maxCost(double px, double py, double qx, double qy) const
    {
        thread_local std::vector<double> ts;
        crossings(px, py, qx, qy, ts);
        const double dx = qx - px, dy = qy - py;
        double worst = std::max(at(px, py), at(qx, qy));
        for (std::size_t i = 0; i + 1 < ts.size() && worst != kInf; ++i)
        {
            const double s = 0.5 * (ts[i] + ts[i + 1]);
            worst = std::max(worst, at(px + s * dx, py + s * dy));
        }
        return worst;
    }

    /// torchprox's objective of one segment, L + w * integral c ds, by the midpoint rule on
    /// pieces of at most a quarter cell (torchprox.planning.trrt.Segments.objective), metres.
    double objective(double px, double py, double qx, double qy, double w) const
    {
        const double dx = qx - px, dy = qy - py;
        const double length = std::hypot(dx, dy);
        const double n = std::max(1.0, std::ceil(length / (res / 4.0) - 1e-9));
        double total = 0.0;
        for (double k = 0.0; k < n; k += 1.0)
        {
            const double s = (k + 0.5) / n;
            total += at(px + s * dx, py + s * dy);
        }
        return length + w * total * (length / n);
    }
};

double X(const ob::State *s)
{
    return s->as<ob::RealVectorStateSpace::StateType>()->values[0];
}
double Y(const ob::State *s)
{
    return s->as<ob::RealVectorStateSpace::StateType>()->values[1];
}

/// Valid: inside the grid and in a finite-cost cell.
class GridValidityChecker : public ob::StateValidityChecker
{
public:
    GridValidityChecker(const ob::SpaceInformationPtr &si, std::shared_ptr<const CostGrid> grid)
      : ob::StateValidityChecker(si), grid_(std::move(grid))
    {
    }
    bool isValid(const ob::State *s) const override
    {
        return std::isfinite(grid_->at(X(s), Y(s)));
    }

private:
    std::shared_ptr<const CostGrid> grid_;
};

/// Exact motion check: every cell the straight segment touches is inside the grid and finite.
class GridMotionValidator : public ob::MotionValidator
{
public:
    GridMotionValidator(const ob::SpaceInformationPtr &si, std::shared_ptr<const CostGrid> grid)
      : ob::MotionValidator(si), grid_(std::move(grid))
    {
    }

    bool checkMotion(const ob::State *s1, const ob::State *s2) const override
    {
        const bool ok = std::isfinite(grid_->maxCost(X(s1), Y(s1), X(s2), Y(s2)));
        if (ok)
            ++valid_;
        else
            ++invalid_;
        return ok;
    }

    /// As above; on failure lastValid gets the parameter t where the segment enters its first
    /// invalid cell (the start of that piece; 0 if s1's own cell is invalid) and, if non-null,
    /// the state there.
    bool checkMotion(const ob::State *s1, const ob::State *s2,
                     std::pair<ob::State *, double> &lastValid) const override
    {
        const double px = X(s1), py = Y(s1), qx = X(s2), qy = Y(s2);
        std::vector<double> ts;
        grid_->crossings(px, py, qx, qy, ts);
        double bad_t = -1.0;
        if (!std::isfinite(grid_->at(px, py)))
            bad_t = 0.0;
        for (std::size_t i = 0; bad_t < 0.0 && i + 1 < ts.size(); ++i)
        {
            const double s = 0.5 * (ts[i] + ts[i + 1]);
            if (!std::isfinite(grid_->at(px + s * (qx - px), py + s * (qy - py))))
                bad_t = ts[i];
        }
        if (bad_t < 0.0 && !std::isfinite(grid_->at(qx, qy)))
            bad_t = ts[ts.size() - 2];
        if (bad_t < 0.0)
        {
            ++valid_;
            return true;
        }
        lastValid.second = bad_t;
        if (lastValid.first != nullptr)
            si_->getStateSpace()->interpolate(s1, s2, bad_t, lastValid.first);
        ++invalid_;
        return false;
    }

private:
    std::shared_ptr<const CostGrid> grid_;
};

/// The objective T-RRT runs with. OMPL's TRRT (1.5) feeds opt->motionCost(q_near, q_new) to its
/// transition test as the cost *increase* dCost (accepted outright when < 1e-4, otherwise iff
/// exp(-dCost / T) > 0.5) and compares it to setCostThreshold's value; it stores
/// opt->stateCost(q) per node (for the cost range that scales its temperature decrease). This is
/// OMPL's own MechanicalWorkOptimizationObjective (motionCost = max(0, c(s2) - c(s1)) +
/// 1e-5 |s2 - s1|, OMPL's default objective for TRRT), with stateCost the cell cost. With
/// cMaxOnStates (torchprox's SPEC decision 11), a motion whose end cell costs more than c_max, or
/// whose segment crosses a cell costing more than max(c_max, c(s1)), costs inf, which every
/// transition test refuses.
class GridWorkObjective : public ob::MechanicalWorkOptimizationObjective
{
public:
    GridWorkObjective(const ob::SpaceInformationPtr &si, std::shared_ptr<const CostGrid> grid, double cMax,
                      bool cMaxOnStates)
      : ob::MechanicalWorkOptimizationObjective(si), grid_(std::move(grid)), cMax_(cMax), cMaxOnStates_(cMaxOnStates)
    {
        description_ = "grid mechanical work";
    }

    ob::Cost stateCost(const ob::State *s) const override
    {
        return ob::Cost(grid_->at(X(s), Y(s)));
    }

    ob::Cost motionCost(const ob::State *s1, const ob::State *s2) const override
    {
        if (cMaxOnStates_ && !edgeAllowed(s1, s2))
            return infiniteCost();
        return ob::MechanicalWorkOptimizationObjective::motionCost(s1, s2);
    }

    /// torchprox's transition-test c_max rule for the edge s1 -> s2 (always true without
    /// cMaxOnStates); also false for an edge through a lethal cell.
    bool edgeAllowed(const ob::State *s1, const ob::State *s2) const
    {
        const double worst = grid_->maxCost(X(s1), Y(s1), X(s2), Y(s2));
        if (!std::isfinite(worst))
            return false;
        if (!cMaxOnStates_)
            return true;
        const double ci = grid_->at(X(s1), Y(s1)), cj = grid_->at(X(s2), Y(s2));
        return !(cj > cMax_) && !(worst > std::max(cMax_, ci));
    }

private:
    std::shared_ptr<const CostGrid> grid_;
    double cMax_;
    bool cMaxOnStates_;
};

/// The objective PathSimplifier runs with: torchprox's J = L + w integral c ds of each segment
/// (metres); with cMaxOnStates, inf for a segment through a cell costing more than
/// max(c_max, c(s1), c(s2)) (torchprox's smoothing rule), so no simplification creates one.
class GridPathObjective : public ob::OptimizationObjective
{
public:
    GridPathObjective(const ob::SpaceInformationPtr &si, std::shared_ptr<const CostGrid> grid, double w, double cMax,
                      bool cMaxOnStates)
      : ob::OptimizationObjective(si), grid_(std::move(grid)), w_(w), cMax_(cMax), cMaxOnStates_(cMaxOnStates)
    {
        description_ = "grid path objective L + w * integral c ds";
    }

    ob::Cost stateCost(const ob::State *s) const override
    {
        return ob::Cost(grid_->at(X(s), Y(s)));
    }

    ob::Cost motionCost(const ob::State *s1, const ob::State *s2) const override
    {
        const double px = X(s1), py = Y(s1), qx = X(s2), qy = Y(s2);
        const double worst = grid_->maxCost(px, py, qx, qy);
        if (!std::isfinite(worst))
            return infiniteCost();
        if (cMaxOnStates_ && worst > std::max({cMax_, grid_->at(px, py), grid_->at(qx, qy)}))
            return infiniteCost();
        return ob::Cost(grid_->objective(px, py, qx, qy, w_));
    }

private:
    std::shared_ptr<const CostGrid> grid_;
    double w_, cMax_;
    bool cMaxOnStates_;
};

// ---------------------------------------------------------------------------------------------
// Input

[[noreturn]] void fail(const std::string &message)
{
    throw std::invalid_argument(message);
}

using Params = std::map<std::string, std::string>;

Params readParams(const std::string &path)
{
    std::ifstream in(path);
    if (!in)
        fail("cannot open " + path);
    Params params;
    std::string line;
    while (std::getline(in, line))
    {
        std::istringstream words(line);
        std::string key, value;
        if (!(words >> key))
            continue;
        if (!(words >> value))
            fail("no value for key '" + key + "' in " + path);
        params[key] = value;
    }
    return params;
}

const std::string &raw(const Params &p, const std::string &key)
{
    auto it = p.find(key);
    if (it == p.end())
        fail("problem.txt lacks key '" + key + "'");
    return it->second;
}

bool isDefault(const Params &p, const std::string &key)
{
    return raw(p, key) == "default";
}

double real(const Params &p, const std::string &key)
{
    const std::string &s = raw(p, key);
    char *end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (end == s.c_str() || *end != '\0')
        fail("problem.txt: '" + key + "' is not a number: " + s);
    return v;
}

long long integer(const Params &p, const std::string &key)
{
    const std::string &s = raw(p, key);
    char *end = nullptr;
    const long long v = std::strtoll(s.c_str(), &end, 10);
    if (end == s.c_str() || *end != '\0')
        fail("problem.txt: '" + key + "' is not an integer: " + s);
    return v;
}

std::vector<double> readCost(const std::string &path, std::size_t n)
{
    std::vector<double> cost(n);
    FILE *f = std::fopen(path.c_str(), "rb");
    if (!f)
        fail("cannot open " + path);
    const std::size_t got = std::fread(cost.data(), sizeof(double), n, f);
    const bool extra = std::fgetc(f) != EOF;
    std::fclose(f);
    if (got != n || extra)
        fail(path + " does not hold exactly rows * cols = " + std::to_string(n) + " float64");
    for (double c : cost)
        if (std::isnan(c) || c < 0.0)
            fail(path + ": costs must be >= 0 or inf (no NaN)");
    return cost;
}

// ---------------------------------------------------------------------------------------------
// Output

void writeDouble(std::ostream &out, double v)
{
    if (!std::isfinite(v))
    {
        out << "null";
        return;
    }
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    out << buf;
}

struct RunResult
{
    bool success = false;
    bool goalAppended = false;
    double seconds = 0.0, simplifySeconds = 0.0;
    long long states = -1;
    std::vector<std::pair<double, double>> path;
};

void writeResult(std::ostream &out, const RunResult &r)
{
    out << "{\"success\": " << (r.success ? "true" : "false") << ", \"seconds\": ";
    writeDouble(out, r.seconds);
    out << ", \"simplify_seconds\": ";
    writeDouble(out, r.simplifySeconds);
    out << ", \"states\": ";
    if (r.states >= 0)
        out << r.states;
    else
        out << "null";
    out << ", \"goal_appended\": " << (r.goalAppended ? "true" : "false") << ", \"path\": [";
    for (std::size_t i = 0; i < r.path.size(); ++i)
    {
        out << (i ? ", [" : "[");
        writeDouble(out, r.path[i].first);
        out << ", ";
        writeDouble(out, r.path[i].second);
        out << "]";
    }
    out << "]}\n";
}

// ---------------------------------------------------------------------------------------------

int run(const std::string &dir)
{
    const Params p = readParams(dir + "/problem.txt");

    // Before anything creates an RNG: every RNG below draws its seed from this sequence, in a
    // fixed order, so the runs are repeatable for a seed. OMPL refuses seed 0 (it substitutes 1),
    // hence seed + 1.
    const long long seed = integer(p, "seed");
    if (seed < 0 || seed > 4294967294LL)
        fail("seed must be in [0, 2^32 - 2]");
    ompl::RNG::setSeed(static_cast<std::uint_fast32_t>(seed + 1));
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);

    auto grid = std::make_shared<CostGrid>();
    grid->rows = static_cast<int>(integer(p, "rows"));
    grid->cols = static_cast<int>(integer(p, "cols"));
    grid->x0 = real(p, "x0");
    grid->y0 = real(p, "y0");
    grid->res = real(p, "resolution");
    if (grid->rows <= 0 || grid->cols <= 0)
        fail("rows and cols must be > 0");
    if (!(std::isfinite(grid->res) && grid->res > 0.0))
        fail("resolution must be a finite number of metres > 0");
    grid->cost = readCost(dir + "/cost.f64", static_cast<std::size_t>(grid->rows) * grid->cols);
    std::shared_ptr<const CostGrid> cgrid = grid;

    const double sx = real(p, "sx"), sy = real(p, "sy"), gx = real(p, "gx"), gy = real(p, "gy");
    const long long nRuns = integer(p, "n_runs");
    const double range = real(p, "range"), goalBias = real(p, "goal_bias"), maxCost = real(p, "max_cost");
    const bool cMaxOnStates = integer(p, "c_max_on_states") != 0;
    const double timeLimit = real(p, "time_limit");
    const bool simplify = integer(p, "simplify") != 0;
    const long long shortcutSteps = integer(p, "shortcut_steps"), perturbSteps = integer(p, "perturb_steps");
    const double perturbStep = real(p, "perturb_step"), costWeight = real(p, "cost_weight");
    if (nRuns < 0)
        fail("n_runs must be >= 0");
    if (!(range > 0.0) || !(timeLimit > 0.0) || shortcutSteps < 0 || perturbSteps < 0 || !(perturbStep > 0.0))
        fail("range, time_limit and perturb_step must be > 0, shortcut/perturb steps >= 0");

    const std::string outPath = dir + "/results.jsonl";
    std::ofstream out(outPath);
    if (!out)
        fail("cannot write " + outPath);

    for (long long runIndex = 0; runIndex < nRuns; ++runIndex)
    {
        // A fresh space, planner and problem per run: nothing carries over (tree, temperature,
        // RNG states), and each run creates its RNGs in the same order.
        auto space = std::make_shared<ob::RealVectorStateSpace>(2);
        ob::RealVectorBounds bounds(2);
        bounds.setLow(0, grid->x0);
        bounds.setHigh(0, grid->x0 + grid->cols * grid->res);
        bounds.setLow(1, grid->y0);
        bounds.setHigh(1, grid->y0 + grid->rows * grid->res);
        space->setBounds(bounds);

        og::SimpleSetup ss(space);
        const ob::SpaceInformationPtr &si = ss.getSpaceInformation();
        ss.setStateValidityChecker(std::make_shared<GridValidityChecker>(si, cgrid));
        si->setMotionValidator(std::make_shared<GridMotionValidator>(si, cgrid));
        auto workObjective = std::make_shared<GridWorkObjective>(si, cgrid, maxCost, cMaxOnStates);
        ss.setOptimizationObjective(workObjective);

        ob::ScopedState<ob::RealVectorStateSpace> start(space), goal(space);
        start[0] = sx;
        start[1] = sy;
        goal[0] = gx;
        goal[1] = gy;
        ss.setStartAndGoalStates(start, goal, range);

        auto planner = std::make_shared<og::TRRT>(si);
        planner->setRange(range);
        planner->setGoalBias(goalBias);
        planner->setCostThreshold(maxCost);
        if (!isDefault(p, "init_temperature"))
            planner->setInitTemperature(real(p, "init_temperature"));
        if (!isDefault(p, "temp_change_factor"))
            planner->setTempChangeFactor(real(p, "temp_change_factor"));
        if (!isDefault(p, "frontier_threshold"))
            planner->setFrontierThreshold(real(p, "frontier_threshold"));
        if (!isDefault(p, "frontier_node_ratio"))
            planner->setFrontierNodeRatio(real(p, "frontier_node_ratio"));
        ss.setPlanner(planner);
        ss.setup();  // outside the timing: SimpleSetup::solve's own setup() is then a no-op

        RunResult r;
        const auto t0 = std::chrono::steady_clock::now();
        ss.solve(timeLimit);
        const auto t1 = std::chrono::steady_clock::now();
        r.seconds = std::chrono::duration<double>(t1 - t0).count();
        r.success = ss.haveExactSolutionPath();

        ob::PlannerData data(si);
        ss.getPlannerData(data);
        r.states = static_cast<long long>(data.numVertices());

        // The simplifier, and the sampler its perturbPath allocates, are created in every run,
        // simplifying or not, succeeding or not: every run then creates the same RNGs, so run k's
        // tree is the same whether or not runs 0..k-1 were simplified.
        auto pathObjective = std::make_shared<GridPathObjective>(si, cgrid, costWeight, maxCost, cMaxOnStates);
        og::PathSimplifier simplifier(si, ss.getGoal(), pathObjective);
        bool samplerMade = false;

        if (r.success)
        {
            og::PathGeometric path = ss.getSolutionPath();  // a copy
            // TRRT stops at the first node within `range` of the goal; end the path at the goal
            // itself when the straight edge there is allowed (as torchprox's T-RRT does).
            const ob::State *last = path.getState(path.getStateCount() - 1);
            if (si->distance(last, goal.get()) > 0.0 && si->checkMotion(last, goal.get()) &&
                workObjective->edgeAllowed(last, goal.get()))
            {
                path.append(goal.get());
                r.goalAppended = true;
            }
            if (simplify)
            {
                // OMPL reads 0 steps as "as many as the path has states", so 0 skips a pass here.
                const auto s0 = std::chrono::steady_clock::now();
                if (shortcutSteps > 0)
                    simplifier.shortcutPath(path, shortcutSteps, shortcutSteps);
                if (perturbSteps > 0)
                {
                    simplifier.perturbPath(path, perturbStep, perturbSteps, perturbSteps);
                    samplerMade = true;
                }
                if (shortcutSteps > 0)
                    simplifier.shortcutPath(path, shortcutSteps, shortcutSteps);
                const auto s1 = std::chrono::steady_clock::now();
                r.simplifySeconds = std::chrono::duration<double>(s1 - s0).count();
            }
            for (std::size_t i = 0; i < path.getStateCount(); ++i)
                r.path.emplace_back(X(path.getState(i)), Y(path.getState(i)));
        }
        if (!samplerMade)
            si->allocStateSampler();  // the RNG perturbPath would have created (see above)

        writeResult(out, r);
    }
    out.flush();
    if (!out)
        fail("error writing " + outPath);
    return 0;
}
}  // namespace

int main(int argc, char **argv)
{
    if (argc != 2)
    {
        std::fprintf(stderr, "usage: %s DIR  (DIR holds problem.txt and cost.f64; results.jsonl is written)\n",
                     argv[0]);
        return 2;
    }
    try
    {
        return run(argv[1]);
    }
    catch (const std::invalid_argument &e)
    {
        std::fprintf(stderr, "ompl_trrt: %s\n", e.what());
        return 2;
    }
    catch (const std::exception &e)
    {
        std::fprintf(stderr, "ompl_trrt: OMPL error: %s\n", e.what());
        return 3;
    }
}
