// The promise of ShapeStatus::converged (docs/concepts.md#shapefunctionfamily): finite N and grad N
// with partition of unity and linear reproduction to shape_consistency_tolerance, for both families
// in 2D and 3D, on the small clouds of issue 17 (found by a random search over clouds whose node
// spacings differ by up to 1e6, on which the code before the check said converged with NaN values
// or a consistency error up to 1e-5), and invalid input rejected before any arithmetic.
#include <meld/approx/maxent.hpp>
#include <meld/approx/mls.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

namespace {

using meld::ShapeStatus;

template <int Dim>
struct Cloud {
  std::vector<double> x;      // the evaluation point
  std::vector<double> nodes;  // node by node, Dim coordinates each
  std::vector<double> radii;  // one per node
  meld::Vec<Dim> point() const { return Eigen::Map<const meld::Vec<Dim>>(x.data()); }
  meld::PointMatrix<Dim> X() const {
    return Eigen::Map<const meld::PointMatrix<Dim>>(nodes.data(), Dim,
                                                    static_cast<Eigen::Index>(radii.size()));
  }
  Eigen::VectorXd d() const {
    return Eigen::Map<const Eigen::VectorXd>(radii.data(), static_cast<Eigen::Index>(radii.size()));
  }
};

// Consistency errors of a result, as the check defines them (R: the farthest node with N != 0).
// On a hull face max-ent's grad N is the surface gradient, so M may be a projector instead of I.
template <int Dim>
void check_promise(const Cloud<Dim>& c, const meld::ShapeValues<Dim>& v, bool grad, bool projector_ok) {
  const double tol = meld::shape_consistency_tolerance;
  const meld::Vec<Dim> x = c.point();
  const meld::PointMatrix<Dim> X = c.X();
  REQUIRE(v.N().allFinite());
  if (grad) REQUIRE(v.dN().allFinite());
  double R = 0.0;
  meld::Vec<Dim> lin = meld::Vec<Dim>::Zero(), gsum = lin;
  meld::Mat<Dim> M = meld::Mat<Dim>::Zero();
  for (int a = 0; a < v.n; ++a) {
    const meld::Vec<Dim> y = X.col(a) - x;
    if (v.N()[a] != 0.0) R = std::max(R, y.norm());
    lin += v.N()[a] * y;
    if (grad) {
      gsum += v.dN().col(a);
      M += y * v.dN().col(a).transpose();
    }
  }
  CHECK(std::abs(v.N().sum() - 1.0) <= tol);
  CHECK(lin.cwiseAbs().maxCoeff() <= tol * R);
  if (!grad) return;
  CHECK(R * gsum.cwiseAbs().maxCoeff() <= tol);
  const double off_identity = (M - meld::Mat<Dim>::Identity()).cwiseAbs().maxCoeff();
  const double off_projector =
      std::max((M - M.transpose()).cwiseAbs().maxCoeff(), (M * M - M).cwiseAbs().maxCoeff());
  CHECK(std::min(off_identity, projector_ok ? off_projector : off_identity) <= tol);
}

// Evaluates with and without gradients; whatever the status, converged must keep its promise,
// and any other status must leave N (and grad N) zero.
template <int Dim, class Family>
void never_falsely_converged(const Family& family, const Cloud<Dim>& c, bool projector_ok) {
  meld::ShapeValues<Dim> v;
  const ShapeStatus st = family.evaluate(c.point(), c.X(), c.d(), v);
  INFO("status ", std::string(meld::to_string(st)));
  if (st == ShapeStatus::converged) {
    check_promise<Dim>(c, v, true, projector_ok);
  } else {
    CHECK(v.N().isZero(0.0));
    CHECK(v.dN().isZero(0.0));
  }
  const ShapeStatus sv = family.evaluate_values(c.point(), c.X(), c.d(), v);
  if (sv == ShapeStatus::converged) check_promise<Dim>(c, v, false, projector_ok);
}

// Max-ent: the point is a node that lies on the hull of nodes spaced 1e-6 to 1 apart. Newton runs
// lambda off along the hull normal until the other nodes' N underflow; the Hessian of the face
// problem became subnormal, its inverse infinite, and N = NaN came back as converged.
const Cloud<2> maxent_2d_a{
    {-0.0021100054113905769, -0.002123089482005533},
    {-0.0021100054113905769, -0.002123089482005533, 0.00042902377592493856, -0.00014873799419729558,
     -0.00015511303268731972, -0.00014939904494116579, -2.1008049092253741e-06, 1.278795764581511e-06,
     -0.00016357012753086348, -0.0005052173482158847, 0.00077041098155768042, 6.2883885493571331e-05,
     -0.11922881806862443, 0.16320530883296672},
    {0.20851038384653992, 0.011693309779490665, 0.0061841660827065877, 0.0044554379330002565,
     0.0084717861205643782, 0.0073987451229528701, 0.20851038384653992}};
const Cloud<2> maxent_2d_b{
    {-7.4680118878456719e-07, 5.2932799211994323e-06},
    {-7.4680118878456719e-07, 5.2932799211994323e-06, -5.3185868350691162e-06, 4.5228033173328604e-06,
     -0.0024942225100950672, 0.0020677705451590434, 0.0094792800442400366, -0.018967842907430532,
     -0.00014714130462967575, -1.6099827179836189e-05, 1.1129784280114367e-07, 5.6117751032317978e-07},
    {0.05673020853717347, 1.8344877913135983e-05, 0.011897076641239505, 0.05673020853717347,
     0.00028292158744446378, 1.6163811580354364e-05}};
const Cloud<3> maxent_3d_a{
    {8.9473041340522616e-07, 5.7899264403871833e-05, 4.8113397758438652e-05},
    {8.9473041340522616e-07,  5.7899264403871833e-05,  4.8113397758438652e-05,  -7.5504110070839024e-06,
     -1.6901755273292807e-05, -1.8829699835774934e-06, -0.0069605897127863843,  -0.0014169089681541967,
     0.0023259195332486367,   -1.6054864601739415e-05, -4.0839463160018599e-06, 1.9624799044493495e-06,
     -1.220373570001584e-05,  -1.8990166173223723e-05, -1.2459755851208997e-05, -0.18671685241611097,
     -0.27347037006455532,    -0.82038101788515438,    -0.27260521424583684,    -0.096457068950605795,
     0.36458433755978503,     0.0034758017522491798,   -0.0085873016295615005,  -0.016988763934258095},
    std::vector<double>(8, 2.3174348177256219)};
const Cloud<3> maxent_3d_b{
    {6.5968560930557675e-05, 9.1724201796308075e-05, -0.00061108482161888677},
    {6.5968560930557675e-05,  9.1724201796308075e-05,  -0.00061108482161888677, -9.5874086374685365e-07,
     1.764699050655152e-06,   2.4443068602771894e-06,  -9.6286397755763271e-07, -5.2682699356554162e-07,
     -1.0448531279559542e-06, -1.3877653845949545e-05, 5.4639857198934843e-06,  -9.0154574307861756e-06,
     5.0812407308917856e-05,  0.00036201506280239489,  0.0009279874301729331,   1.5190764700133255e-05,
     -2.9833055900199699e-05, 1.5748216589032248e-05,  4.0974496715009785e-05,  -4.6509119011054827e-05,
     8.1269024272034748e-06,  -0.0055839656496872716,  -0.025423795345212254,   0.030168199934926691,
     -0.018860512787698038,   -0.020494837881818183,   0.0026336513221495452},
    {0.049082860995529394, 0.0014129061194356029, 0.0012035792292234772, 0.0007121506961436894,
     0.00403212076184928, 0.0013193925504033947, 0.0007380518708126918, 0.049082860995529394,
     0.028802246467212543}};

// MLS: Dim + 1 or a few more nodes, two of them 1e-5 apart and the rest 1e-2 to 1e-1 away. The
// moment matrix passes rcond = 1e-10, and its cofactor inverse (not backward stable) left
// sum N_a (X_a - x) off by 4e-7 R (2D) and sum N_a off by 1e-5 (3D).
const Cloud<2> mls_2d_a{{0.086537359960413757, 0.062921606261423541},
                        {0.28872491379084897, 0.20995283934971065, 5.8680989289945557e-06,
                         -1.3587147474324528e-05, -9.863272767375832e-06, -8.7100397873707718e-06},
                        {0.26245709420342017, 0.24534771194610996, 0.32745554489912687}};
const Cloud<2> mls_2d_b{
    {-0.2341842737998, -0.16702812822027616},
    {-0.25798892592844164, -0.18400639697865909, 0.00011671039827463041, 8.3117874440050843e-05,
     1.2257644072638297e-06, 1.5615568185505065e-06, 2.0319578307069704e-06, 1.1834318647445773e-06,
     5.4143837573397899e-05, -6.2138604920318515e-05, 4.5319466944859673e-06, 1.0719678228307644e-06,
     1.4322559704020126e-06, 4.6915893446373217e-07},
    {0.058241137017029446, 1.0765155872186241, 0.57111955111995993, 0.73783113579997106, 0.63018621713279221,
     1.0761100337587612, 0.62220523652469528}};
const Cloud<3> mls_3d_a{
    {-0.0029352307554844502, -0.0041629966167113855, -0.0047889942671416998},
    {-0.0034306055700933781, -0.0046613871136846601, -0.0054465096113722414, 0.0049641242996781489,
     0.0037844471684936949, 0.0056958891082774738, -1.5611665228475898e-05, -5.5006595554645388e-06,
     3.5461363655438937e-06, -5.2293454306849074e-06, 3.1138891464467054e-06, 8.0793682165296429e-06},
    {0.0010008541052659843, 0.029510533486797941, 0.021336380855266138, 0.024741741635264377}};
const Cloud<3> mls_3d_b{
    {0.09246778183976273, 0.059588403383777064, -0.0058224132400824845},
    {-8.2742883571565486e-07, -7.8276565565426442e-07, -8.6184772348985107e-07, 0.12242257664524382,
     0.07889205527008307, -0.0077082789277683013, -0.0005597654257105297, 0.0030205032347025446,
     0.0020011445550321902, 0.00041900939471297224, -0.0005102094179718588, 0.00084118351505731452,
     0.0012050721660352818, -0.0014860138799522207, 0.001779637245777711, -0.00014924965827334421,
     -0.00039466932144031154, -0.00041363933076054275},
    {0.37319295141896935, 0.035769412831576447, 0.43317413396183324, 0.39789313301042067, 0.42892137960753246,
     0.28297379620859386}};

}  // namespace

TEST_CASE("shape functions: max-ent never reports converged with NaN values (issue 17 clouds, 2D and 3D)") {
  SUBCASE("2D a") { never_falsely_converged<2>(meld::MaxEnt<2>(), maxent_2d_a, true); }
  SUBCASE("2D b") { never_falsely_converged<2>(meld::MaxEnt<2>(), maxent_2d_b, true); }
  SUBCASE("3D a") { never_falsely_converged<3>(meld::MaxEnt<3>(), maxent_3d_a, true); }
  SUBCASE("3D b") { never_falsely_converged<3>(meld::MaxEnt<3>(), maxent_3d_b, true); }
}

TEST_CASE("shape functions: MLS never reports converged with an inaccurate partition of unity (2D and 3D)") {
  SUBCASE("2D a") { never_falsely_converged<2>(meld::MLS<2>(), mls_2d_a, false); }
  SUBCASE("2D b") { never_falsely_converged<2>(meld::MLS<2>(), mls_2d_b, false); }
  SUBCASE("3D a") { never_falsely_converged<3>(meld::MLS<3>(), mls_3d_a, false); }
  SUBCASE("3D b") { never_falsely_converged<3>(meld::MLS<3>(), mls_3d_b, false); }
}

TEST_CASE("shape functions: MLS solves an ill-conditioned moment matrix to round-off, not to eps cond(A)") {
  // The 2D cloud whose linear reproduction was off by 4e-7 R: iterative refinement of the solve
  // makes N consistent to round-off. (Its gradients stay inaccurate: their consistency is limited
  // by the conditioning itself, and evaluate() says so.)
  meld::ShapeValues<2> v;
  REQUIRE(meld::MLS<2>().evaluate_values(mls_2d_a.point(), mls_2d_a.X(), mls_2d_a.d(), v) ==
          ShapeStatus::converged);
  check_promise<2>(mls_2d_a, v, false, false);
  CHECK(std::abs(v.N().sum() - 1.0) < 1e-11);
  CHECK(meld::MLS<2>().evaluate(mls_2d_a.point(), mls_2d_a.X(), mls_2d_a.d(), v) == ShapeStatus::inaccurate);
}

namespace {

// Every way an input can be invalid, for one family in one dimension: each must give
// invalid_input, with N and grad N zero, and never converged.
template <int Dim, class Family>
void rejects_invalid_input(const Family& family) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  meld::PointMatrix<Dim> X(Dim, Dim + 3);
  X.setZero();
  for (int k = 0; k < Dim; ++k) X(k, k + 1) = 1.0;
  X.col(Dim + 1).setConstant(1.0);
  X.col(Dim + 2).setConstant(0.5);
  const Eigen::VectorXd d = Eigen::VectorXd::Constant(Dim + 3, 2.5);
  const meld::Vec<Dim> x = meld::Vec<Dim>::Constant(0.3);
  meld::ShapeValues<Dim> v;
  REQUIRE(family.evaluate(x, X, d, v) == ShapeStatus::converged);  // the valid cloud works

  auto expect_invalid = [&](const meld::Vec<Dim>& xi, const meld::PointMatrix<Dim>& Xi,
                            const Eigen::VectorXd& di) {
    v.N().setConstant(7.0);
    const ShapeStatus st = family.evaluate(xi, Xi, di, v);
    CHECK(st != ShapeStatus::converged);
    CHECK(st == ShapeStatus::invalid_input);
    CHECK(v.status == st);
    CHECK(v.N().isZero(0.0));
    CHECK(v.dN().isZero(0.0));
    CHECK(family.evaluate_values(xi, Xi, di, v) == ShapeStatus::invalid_input);
  };
  for (double bad : {nan, inf, -inf}) {
    CAPTURE(bad);
    meld::Vec<Dim> xb = x;
    xb[Dim - 1] = bad;
    expect_invalid(xb, X, d);
    meld::PointMatrix<Dim> Xb = X;
    Xb(0, 2) = bad;
    expect_invalid(x, Xb, d);
    Eigen::VectorXd db = d;
    db[1] = bad;
    expect_invalid(x, X, db);
  }
  for (double r : {0.0, -1.0, -0.0}) {
    CAPTURE(r);
    Eigen::VectorXd db = d;
    db[3] = r;
    expect_invalid(x, X, db);
  }
  Eigen::VectorXd zero = Eigen::VectorXd::Zero(Dim + 3);
  expect_invalid(x, X, zero);
}

}  // namespace

TEST_CASE("shape functions: NaN, infinite, zero and negative inputs are invalid_input, never converged") {
  SUBCASE("max-ent 2D") { rejects_invalid_input<2>(meld::MaxEnt<2>()); }
  SUBCASE("max-ent 3D") { rejects_invalid_input<3>(meld::MaxEnt<3>()); }
  SUBCASE("MLS 2D") { rejects_invalid_input<2>(meld::MLS<2>()); }
  SUBCASE("MLS 3D") { rejects_invalid_input<3>(meld::MLS<3>()); }
}

TEST_CASE("shape functions: the statuses of the consistency check have names") {
  CHECK(meld::to_string(ShapeStatus::invalid_input) == "invalid_input");
  CHECK(meld::to_string(ShapeStatus::non_finite) == "non_finite");
  CHECK(meld::to_string(ShapeStatus::inaccurate) == "inaccurate");
}
