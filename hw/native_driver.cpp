// famnn's native driver of famnn_nav, verilated (famnn.hw.native): batches of observations in, decisions out,
// no Python per clock.
//
// The top is famnn_native, the wrapper famnn.hw.native.wrapper_verilog writes from famnn_nav.json: whatever
// famnn_nav's ports are, the wrapper shows one input stream (in_payload/in_valid/in_ready) and one output
// stream (out_payload/out_valid), so this file does not change when famnn_nav's port list does.
// Payloads cross the C boundary as 32-bit words (Verilator's word layout: word k holds bits 32k..32k+31);
// Python packs and unpacks them from the fields of famnn_nav.json.
//
// Handshakes: an input is taken on a rising edge where in_valid && in_ready, an output on one where
// out_valid (the wrapper holds famnn_nav's output ready high: the driver never back-pressures). The driver
// samples both after settling the clock-low half of the cycle, so it follows the design's ready and valid,
// whatever its latency or interval.
//
// Host writes (famnn_write) go through the wrapper's wr_payload/wr_valid/wr_ready, a register slice in front of
// famnn_nav's wr stream, when famnn_nav has one (-DFAMNN_WR_BITS=.., 0 when it has none).
//
// Compiled with -DFAMNN_IN_BITS=.. -DFAMNN_OUT_BITS=.. -DFAMNN_WR_BITS=.. and the root members of the LFSR's state and advance
// registers (-DFAMNN_LFSR_MEMBER=.., -DFAMNN_ADVANCE_MEMBER=..), made public by native.vlt.
#include <cstdint>

#include "Vfamnn_native.h"
#include "Vfamnn_native___024root.h"
#include "verilated.h"

namespace {
constexpr int IN_WORDS = (FAMNN_IN_BITS + 31) / 32;
constexpr int OUT_WORDS = (FAMNN_OUT_BITS + 31) / 32;
constexpr int WR_WORDS = (FAMNN_WR_BITS + 31) / 32;

struct Handle {
    VerilatedContext* ctx;
    Vfamnn_native* top;
    uint64_t cycles;
};

template <int WORDS = IN_WORDS, typename P>
inline void set_words(P& port, const uint32_t* w) {
    if constexpr (WORDS == 1) {
        port = w[0];
    } else if constexpr (WORDS == 2) {
        port = (static_cast<uint64_t>(w[1]) << 32) | w[0];
    } else {
        for (int k = 0; k < WORDS; ++k) port[k] = w[k];
    }
}

template <typename P>
inline void get_words(const P& port, uint32_t* w) {
    if constexpr (OUT_WORDS == 1) {
        w[0] = static_cast<uint32_t>(port);
    } else if constexpr (OUT_WORDS == 2) {
        w[0] = static_cast<uint32_t>(port);
        w[1] = static_cast<uint32_t>(static_cast<uint64_t>(port) >> 32);
    } else {
        for (int k = 0; k < OUT_WORDS; ++k) w[k] = port[k];
    }
}

// One clock with the inputs already set: settle with clk low, sample the handshakes the rising edge
// completes (and the output it takes), then raise the clock.
inline void tick(Handle* h, bool& in_fire, bool& out_fire, uint32_t* out_words) {
    Vfamnn_native* t = h->top;
    t->clk = 0;
    t->eval();
    in_fire = t->in_valid && t->in_ready;
    out_fire = t->out_valid;
    if (out_fire && out_words) get_words(t->out_payload, out_words);
    t->clk = 1;
    t->eval();
    h->cycles++;
}
}  // namespace

extern "C" {

int famnn_in_bits() { return FAMNN_IN_BITS; }
int famnn_out_bits() { return FAMNN_OUT_BITS; }
int famnn_in_words() { return IN_WORDS; }
int famnn_out_words() { return OUT_WORDS; }
int famnn_wr_words() { return WR_WORDS; }

void* famnn_create() {
    auto* h = new Handle;
    h->ctx = new VerilatedContext;
    h->top = new Vfamnn_native{h->ctx, "famnn_native"};
    h->cycles = 0;
    h->top->clk = 0;
    h->top->rst = 0;
    h->top->in_valid = 0;
#if FAMNN_WR_BITS
    h->top->wr_valid = 0;
#endif
    h->top->eval();
    return h;
}

void famnn_destroy(void* p) {
    auto* h = static_cast<Handle*>(p);
    // The calling thread's current context must be this instance's when it is torn down (with two
    // instances in a process, tearing one down under the other's context deadlocks or aborts).
    Verilated::threadContextp(h->ctx);
    h->top->final();
    delete h->top;
    delete h->ctx;
    delete h;
}

// rst high for `cycles` clocks, then low; the wrapper registers rst, so two idle clocks follow.
void famnn_reset(void* p, int cycles) {
    auto* h = static_cast<Handle*>(p);
    bool a, b;
    h->top->rst = 1;
    h->top->in_valid = 0;
    for (int k = 0; k < cycles; ++k) tick(h, a, b, nullptr);
    h->top->rst = 0;
    tick(h, a, b, nullptr);
    tick(h, a, b, nullptr);
}

void famnn_set_lfsr(void* p, uint32_t state) {
    static_cast<Handle*>(p)->top->rootp->FAMNN_LFSR_MEMBER = static_cast<uint16_t>(state);
}

uint32_t famnn_get_lfsr(void* p) { return static_cast<Handle*>(p)->top->rootp->FAMNN_LFSR_MEMBER; }

uint64_t famnn_cycles(void* p) { return static_cast<Handle*>(p)->cycles; }

// Stream n observations (in_words: n * IN_WORDS) from one LFSR state and collect n decisions
// (out_words: n * OUT_WORDS). Returns the cycles from the one that accepted the first input to the one
// that delivered the last output, both included (as famnn.hw.streams counts them), or -1 when
// max_cycles passed first.
int64_t famnn_run(void* p, int64_t n, const uint32_t* in_words, uint32_t* out_words, int64_t max_cycles) {
    auto* h = static_cast<Handle*>(p);
    Vfamnn_native* t = h->top;
    int64_t sent = 0, got = 0, cyc = 0, first = -1, last = -1;
    bool in_fire, out_fire;
    if (n > 0) set_words(t->in_payload, in_words);
    while (got < n) {
        t->in_valid = sent < n;
        tick(h, in_fire, out_fire, out_words + got * OUT_WORDS);
        if (in_fire) {
            if (first < 0) first = cyc;
            if (++sent < n) set_words(t->in_payload, in_words + sent * IN_WORDS);
        }
        if (out_fire) {
            ++got;
            last = cyc;
        }
        if (++cyc > max_cycles) {
            t->in_valid = 0;
            return -1;
        }
    }
    t->in_valid = 0;
    return n ? last - first + 1 : 0;
}

// Many vehicles on one instance, streamed: decision k is vehicle k's, from its own LFSR state states[k].
// A decision draws its noise in the cycle its two classifier results join (lfsr.advance high), and the
// LFSR advances at that edge. Decisions join in order, so before every edge the driver loads the state of
// the next decision to join, and after an edge with advance high it stores the advanced state back:
// states[k] ends as vehicle k's state after its decision, as if each vehicle had its own instance (the
// LFSR is the only state a decision leaves behind in famnn_nav).
int64_t famnn_run_vehicles(void* p, int64_t n, const uint32_t* in_words, uint32_t* out_words, uint32_t* states,
                           int64_t max_cycles) {
    auto* h = static_cast<Handle*>(p);
    Vfamnn_native* t = h->top;
    auto* root = t->rootp;
    int64_t sent = 0, got = 0, joined = 0, cyc = 0, first = -1, last = -1;
    if (n > 0) set_words(t->in_payload, in_words);
    while (got < n) {
        t->in_valid = sent < n;
        if (joined < n) root->FAMNN_LFSR_MEMBER = static_cast<uint16_t>(states[joined]);
        t->clk = 0;
        t->eval();
        const bool in_fire = t->in_valid && t->in_ready;
        const bool out_fire = t->out_valid;
        const bool adv = root->FAMNN_ADVANCE_MEMBER;
        if (out_fire) get_words(t->out_payload, out_words + got * OUT_WORDS);
        t->clk = 1;
        t->eval();
        h->cycles++;
        if (adv && joined < n) states[joined++] = root->FAMNN_LFSR_MEMBER;
        if (in_fire) {
            if (first < 0) first = cyc;
            if (++sent < n) set_words(t->in_payload, in_words + sent * IN_WORDS);
        }
        if (out_fire) {
            ++got;
            last = cyc;
        }
        if (++cyc > max_cycles) {
            t->in_valid = 0;
            return -1;
        }
    }
    t->in_valid = 0;
    return n ? last - first + 1 : 0;
}

// Host writes: n words (WR_WORDS each) through the wrapper's wr slice into famnn_nav's wr stream, in order.
// Returns once famnn_nav has taken the last (the slice is empty again, so a decision sent next comes after
// it): the cycles from the one that offered the first word to the one whose edge famnn_nav took the last,
// or -1 when max_cycles passed first. famnn_nav takes a write only when quiet (between decisions).
int64_t famnn_write(void* p, int64_t n, const uint32_t* words, int64_t max_cycles) {
#if FAMNN_WR_BITS
    auto* h = static_cast<Handle*>(p);
    Vfamnn_native* t = h->top;
    int64_t sent = 0, cyc = 0;
    if (n > 0) set_words<WR_WORDS>(t->wr_payload, words);
    while (true) {
        t->wr_valid = sent < n;
        t->clk = 0;
        t->eval();
        const bool taken = t->wr_ready;  // the slice takes the word offered, or famnn_nav its entry, at this edge
        t->clk = 1;
        t->eval();
        h->cycles++;
        ++cyc;
        if (taken) {
            if (sent == n) break;  // valid low: famnn_nav took the slice's last word at this edge
            if (++sent < n) set_words<WR_WORDS>(t->wr_payload, words + sent * WR_WORDS);
        }
        if (cyc > max_cycles) {
            t->wr_valid = 0;
            return -1;
        }
    }
    t->wr_valid = 0;
    return n ? cyc : 0;
#else
    (void)p;
    (void)words;
    (void)max_cycles;
    return n ? -1 : 0;
#endif
}
}
