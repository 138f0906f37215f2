// vlmhrl-bench-gemm: GFLOP/s of the engine's GEMM at the models' shapes next to OpenBLAS sgemm
// at the same shapes and thread counts. OpenBLAS is measured twice: in this process (with the
// environment as it is; these machines set OPENBLAS_CORETYPE=Haswell, which selects AVX2
// kernels) and in a child process started with OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE unset
// (OpenBLAS picks its kernels for the real CPU). Our GEMM does not read either variable.
//
//   vlmhrl-bench-gemm [--min-time S] [--threads 1,2] [--thread-clock] [--paired] [--openblas-only]
// --thread-clock times with the calling thread's CPU time (use with --threads 1 on a busy
// machine); the default is wall-clock time. --paired measures ours and in-process OpenBLAS by
// alternating single calls (ours, OpenBLAS, ours, ...) for 2 x min-time and compares the
// summed times, so both see the same share of a busy machine; the child's column is unchanged.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <map>
#include <string>
#include <tuple>
#include <utility>

#include <vector>

#include <unistd.h>

#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/threads.h"

extern "C" {
void cblas_sgemm(int order, int trans_a, int trans_b, int m, int n, int k, float alpha,
                 const float* a, int lda, const float* b, int ldb, float beta, float* c, int ldc);
void openblas_set_num_threads(int n);
char* openblas_get_corename(void);
}

namespace {

constexpr int kRowMajor = 101, kNoTrans = 111, kTrans = 112;

struct Shape {
  int m, k, n;
  const char* name;
  bool trans_b = false;  // B stored [N,K] (nn.Linear weight layout): C = A B^T
  bool trans_a = false;  // A stored [K,M] (weight gradients): C = A^T B
};

// [M x K] x [K x N]: activations times weights (pytorch-yardstick/roofline.py and the brief).
const Shape kShapes[] = {
    {64, 768, 2304, "64 tok x GPT-2 c_attn"},
    {118, 768, 2304, "LM c_attn, full-history text"},
    {118, 768, 3072, "LM mlp c_fc"},
    {113, 768, 1024, "perceiver to_kv, 49+64 tok"},
    {784, 1152, 128, "skill conv im2col, 16 obs"},
    {784, 6912, 768, "vision conv im2col, 16 img"},
    {4480, 768, 1536, "xattn to_kv, 70 img x 64 lat"},
    {4480, 768, 3072, "perceiver FF up, 70 x 64"},
    {64, 128, 512, "small-LM FF up"},
    {1024, 1024, 1024, "square"},
    {64, 768, 2304, "same, B^T (nn.Linear layout)", true},
    {4480, 768, 1536, "same, B^T (nn.Linear layout)", true},
    // The skill trainer's conv products (skills/src/acmodel.cc, 16 observations, 128 ch).
    {784, 1152, 128, "skill conv fwd, B^T", true},
    {784, 128, 1152, "skill conv dcols"},
    {128, 784, 1152, "skill conv dW, A^T", false, true},
    // A cached proposal: only the new subgoal's ~7 tokens go through the LM (Conv1D layout).
    {7, 128, 384, "small-LM c_attn, 7 new tok"},
    {7, 128, 512, "small-LM c_fc, 7 new tok"},
    {7, 512, 128, "small-LM mlp proj, 7 new tok"},
    {7, 768, 2304, "GPT-2 c_attn, 7 new tok"},
    {12, 768, 3072, "GPT-2 c_fc, 12 new tok"},
    {7, 128, 384, "same, B^T (nn.Linear layout)", true},
};

// Thread CPU time excludes time this thread was descheduled, which makes single-thread
// numbers usable on a busy machine; wall time is what a multi-thread run must be judged by.
bool g_thread_clock = false;

double now() {
  if (g_thread_clock) {
    timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Median seconds per call; calls are batched so each sample lasts at least ~10 ms.
template <class F>
double bench(F fn, double min_time) {
  fn();
  double t = now();
  fn();
  const double one = now() - t;
  const int inner = std::max(1, static_cast<int>(0.01 / std::max(one, 1e-7)));
  std::vector<double> samples;
  const double end = now() + min_time;
  while (samples.size() < 5 || now() < end) {
    t = now();
    for (int i = 0; i < inner; ++i) fn();
    samples.push_back((now() - t) / inner);
  }
  std::sort(samples.begin(), samples.end());
  return samples[samples.size() / 2];
}

struct Data {
  std::vector<float> a, b, c;
  explicit Data(const Shape& s) {
    vlmhrl::model::Rng rng(1);
    a.resize(static_cast<size_t>(s.m) * s.k);  // a is [M,K], or [K,M] for trans_a
    b.resize(static_cast<size_t>(s.k) * s.n);  // b is [K,N], or [N,K] for trans_b
    c.assign(static_cast<size_t>(s.m) * s.n, 0.0f);
    for (float& x : a) x = rng.uniform(-1.0f, 1.0f);
    for (float& x : b) x = rng.uniform(-1.0f, 1.0f);
  }
};

double gflops(const Shape& s, double sec) {
  return 2.0 * s.m * s.k * s.n / sec / 1e9;
}

void call_ours(const Shape& s, Data& d) {
  vlmhrl::model::gemm(s.trans_a, s.trans_b, s.m, s.n, s.k, 1.0f, d.a.data(), s.trans_a ? s.m : s.k,
                      d.b.data(), s.trans_b ? s.k : s.n, 0.0f, d.c.data(), s.n);
}

void call_openblas(const Shape& s, Data& d) {
  cblas_sgemm(kRowMajor, s.trans_a ? kTrans : kNoTrans, s.trans_b ? kTrans : kNoTrans, s.m, s.n,
              s.k, 1.0f, d.a.data(), s.trans_a ? s.m : s.k, d.b.data(), s.trans_b ? s.k : s.n, 0.0f,
              d.c.data(), s.n);
}

double run_openblas(const Shape& s, int threads, double min_time) {
  Data d(s);
  openblas_set_num_threads(threads);
  return gflops(s, bench([&] { call_openblas(s, d); }, min_time));
}

// --paired: GFLOP/s of ours and OpenBLAS from alternating calls, {ours, openblas}.
std::pair<double, double> run_paired(const Shape& s, int threads, double min_time) {
  Data d(s);
  vlmhrl::model::set_num_threads(threads);
  openblas_set_num_threads(threads);
  for (int i = 0; i < 2; ++i) {  // warm up both (buffers, OpenBLAS threads)
    call_ours(s, d);
    call_openblas(s, d);
  }
  double t_ours = 0, t_ob = 0;
  int64_t n = 0;
  while (n < 5 || t_ours + t_ob < 2 * min_time) {
    const double t0 = now();
    call_ours(s, d);
    const double t1 = now();
    call_openblas(s, d);
    const double t2 = now();
    t_ours += t1 - t0;
    t_ob += t2 - t1;
    ++n;
  }
  return {gflops(s, t_ours / n), gflops(s, t_ob / n)};
}

double run_ours(const Shape& s, int threads, double min_time) {
  Data d(s);
  vlmhrl::model::set_num_threads(threads);
  return gflops(s, bench([&] { call_ours(s, d); }, min_time));
}

std::string loadavg() {
  FILE* f = std::fopen("/proc/loadavg", "r");
  if (!f) return "?";
  char buf[128] = {0};
  const size_t n = std::fread(buf, 1, sizeof(buf) - 1, f);
  std::fclose(f);
  std::string s(buf, n);
  return s.substr(0, s.find(' ', s.find(' ', s.find(' ') + 1) + 1));
}

}  // namespace

int main(int argc, char** argv) {
  double min_time = 0.4;
  std::vector<int> threads = {1, 2};
  bool openblas_only = false, paired = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--openblas-only") {
      openblas_only = true;
    } else if (a == "--paired") {
      paired = true;
    } else if (a == "--thread-clock") {
      g_thread_clock = true;
    } else if (a == "--min-time" && i + 1 < argc) {
      min_time = std::atof(argv[++i]);
    } else if (a == "--threads" && i + 1 < argc) {
      threads.clear();
      for (const char* p = argv[++i]; *p;) {
        threads.push_back(std::atoi(p));
        while (*p && *p != ',') ++p;
        if (*p == ',') ++p;
      }
    } else {
      std::fprintf(stderr,
                   "usage: %s [--min-time S] [--threads 1,2] [--thread-clock] [--paired] "
                   "[--openblas-only]\n",
                   argv[0]);
      return 2;
    }
  }
  std::string tlist;
  for (int t : threads) {
    if (!tlist.empty()) tlist += ',';
    tlist += std::to_string(t);
  }

  if (openblas_only) {  // child: machine-readable lines
    std::printf("core %s\n", openblas_get_corename());
    for (const Shape& s : kShapes) {
      for (int t : threads) {
        std::printf("%d %d %d %d %.3f\n", s.trans_a ? -s.m : s.m, s.k, s.trans_b ? -s.n : s.n, t,
                    run_openblas(s, t, min_time));
      }
    }
    return 0;
  }

  // The unset-coretype yardstick first, in a child process.
  std::map<std::tuple<int, int, int, int>, double> unset;
  std::string unset_core = "?";
  {
    const std::string cmd = "env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /proc/" +
                            std::to_string(getpid()) + "/exe --openblas-only --min-time " +
                            std::to_string(min_time) + " --threads " + tlist +
                            (g_thread_clock ? " --thread-clock" : "");
    FILE* p = popen(cmd.c_str(), "r");
    char line[256];
    while (p && std::fgets(line, sizeof(line), p)) {
      int m, k, n, t;
      double g;
      char core[64];
      if (std::sscanf(line, "core %63s", core) == 1) {
        unset_core = core;
      } else if (std::sscanf(line, "%d %d %d %d %lf", &m, &k, &n, &t, &g) == 5) {
        unset[{m, k, n, t}] = g;
      }
    }
    if (p) pclose(p);
  }

  const char* env_core = std::getenv("OPENBLAS_CORETYPE");
  std::printf(
      "GEMM C[M,N] = op(A)[M,K] op(B)[K,N], float32, row-major; GFLOP/s (median; paired: "
      "mean)\n");
  std::printf("OpenBLAS as-is: OPENBLAS_CORETYPE=%s -> core %s; unset: core %s\n",
              env_core ? env_core : "(unset)", openblas_get_corename(), unset_core.c_str());
  std::printf(
      "clock: %s%s; load average at start: %s\n\n", g_thread_clock ? "thread CPU time" : "wall",
      paired ? ", ours and OB as-is paired (alternating calls, mean)" : "", loadavg().c_str());
  std::printf("%-22s %-30s %3s %8s %9s %9s %9s %9s\n", "shape [MxK]x[KxN]", "where", "thr", "ours",
              "OB as-is", "OB unset", "ours/is", "ours/uns");
  for (const Shape& s : kShapes) {
    for (int t : threads) {
      double ours, ob;
      if (paired) {
        std::tie(ours, ob) = run_paired(s, t, min_time);
      } else {
        ours = run_ours(s, t, min_time);
        ob = run_openblas(s, t, min_time);
      }
      const auto it = unset.find({s.trans_a ? -s.m : s.m, s.k, s.trans_b ? -s.n : s.n, t});
      const double obu = it == unset.end() ? 0.0 : it->second;
      char shape[64];
      std::snprintf(shape, sizeof(shape), "[%dx%d]%sx[%dx%d]%s", s.trans_a ? s.k : s.m,
                    s.trans_a ? s.m : s.k, s.trans_a ? "^T" : "", s.trans_b ? s.n : s.k,
                    s.trans_b ? s.k : s.n, s.trans_b ? "^T" : "");
      std::printf("%-22s %-30s %3d %8.1f %9.1f %9.1f %8.0f%% %8.0f%%\n", shape, s.name, t, ours, ob,
                  obu, 100.0 * ours / ob, obu > 0 ? 100.0 * ours / obu : 0.0);
      std::fflush(stdout);
    }
  }
  std::printf("\nload average at end: %s\n", loadavg().c_str());
  return 0;
}
