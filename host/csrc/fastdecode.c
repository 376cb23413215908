/* Bulk decoder for neurohand serial logs: the C twin of shared_protocol's FrameReader +
 * SessionDecoder + spikes.decode. It must give exactly the same spikes and counters; the
 * tests compare the two on clean, damaged and random logs.
 *
 * Protocol constants (NH_*) and the command argument sizes are generated from
 * shared_protocol/constants.py by fastdecode_build.py and prepended to this file.
 */
#include <stdint.h>
#include <string.h>

typedef struct {
    int64_t frames_ok, crc_errors, cobs_errors, short_frames, oversize_frames;
    int64_t version_errors, resyncs, bytes_discarded, pending_bytes;
    int64_t sessions, sequence_gaps, frames_lost, malformed, unknown_types;
    int64_t spike_frames_without_session, spikes;
    int64_t by_type[7];
} nh_counters;

typedef struct {
    int have_hello;
    uint32_t session_id;
    int32_t n_neurons, window;
    int64_t tick;
    int have_layout;          /* a HELLO has been parsed: the layout SESSION frames name */
    uint32_t layout_crc;
    int32_t layout_neurons;
    int64_t layout_run[2];    /* offsets in data of the run holding that HELLO */
    int32_t expected_seq;
    int32_t session_index;
    int have_window;     /* a SPIKES frame of this session has been read */
    int64_t last_window; /* its window start */
    int32_t spikes_seq;  /* its seq, while no other frame with a time came after it; or -1 */
    int unannounced;     /* the device restarted and its HELLO has not arrived yet */
    int32_t known_id;    /* the current session's id when known (HELLO or SESSION), else -1 */
    /* (seq, gap) of the frames since the last one whose time was checked */
    int32_t unchecked_seq[NH_UNCHECKED_MAX], unchecked_gap[NH_UNCHECKED_MAX];
    int n_unchecked;
} nh_session;

/* The CRC table lives in each call's frame, not in a static: cffi releases the GIL around
 * a call, and two threads decoding at once must not share any state. */
static void crc_init(uint16_t table[256]) {
    for (int b = 0; b < 256; b++) {
        uint32_t crc = (uint32_t)b << 8;
        for (int i = 0; i < 8; i++)
            crc = (crc & 0x8000) ? ((crc << 1) ^ 0x1021) : (crc << 1);
        table[b] = (uint16_t)crc;
    }
}

static uint16_t crc16(const uint16_t table[256], const uint8_t *p, int64_t n, uint16_t crc) {
    for (int64_t i = 0; i < n; i++)
        crc = (uint16_t)((crc << 8) ^ table[(crc >> 8) ^ p[i]]);
    return crc;
}

/* COBS-decode src[0:n] into dst; -1 if invalid. The run holds no zero bytes (it was cut at
 * delimiters), so only code bytes pointing past the end can make it invalid. */
static int64_t cobs_decode(const uint8_t *src, int64_t n, uint8_t *dst) {
    int64_t i = 0, out = 0;
    while (i < n) {
        int code = src[i];
        int64_t block_end = i + code;
        if (block_end > n) return -1;
        i++;
        memcpy(dst + out, src + i, (size_t)(block_end - i));
        out += block_end - i;
        i = block_end;
        if (code != 0xFF && i < n) dst[out++] = 0;
    }
    return out;
}

static int64_t unwrap(int64_t reference, int64_t value, int64_t modulo) {
    int64_t d = (value - reference) % modulo;
    if (d < 0) d += modulo;
    if (d >= modulo / 2) d -= modulo;
    return reference + d;
}

static inline uint32_t le16(const uint8_t *p) { return (uint32_t)p[0] | ((uint32_t)p[1] << 8); }
static inline uint32_t le32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* Strict UTF-8 check, as CPython's bytes.decode() applies it. */
static int utf8_valid(const uint8_t *s, int64_t n) {
    int64_t i = 0;
    while (i < n) {
        uint8_t c = s[i];
        if (c < 0x80) { i++; continue; }
        int len;
        uint32_t cp, min;
        if ((c & 0xE0) == 0xC0) { len = 2; cp = c & 0x1F; min = 0x80; }
        else if ((c & 0xF0) == 0xE0) { len = 3; cp = c & 0x0F; min = 0x800; }
        else if ((c & 0xF8) == 0xF0) { len = 4; cp = c & 0x07; min = 0x10000; }
        else return 0;
        if (i + len > n) return 0;
        for (int k = 1; k < len; k++) {
            if ((s[i + k] & 0xC0) != 0x80) return 0;
            cp = (cp << 6) | (s[i + k] & 0x3F);
        }
        if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
        i += len;
    }
    return 1;
}

/* Structural check of a HELLO payload, the same rules as messages.unpack_hello. */
static int hello_valid(const uint8_t *p, int64_t n) {
    if (n < NH_HELLO_FIXED_SIZE) return 0;
    uint32_t tick_us = le32(p + 6), window = le16(p + 10), n_neurons = le16(p + 12);
    uint32_t id_len = p[22];
    if (tick_us == 0 || window == 0 || window > NH_MAX_WINDOW_TICKS) return 0;
    if (id_len > NH_MAX_DEVICE_ID) return 0;
    int64_t pos = NH_HELLO_FIXED_SIZE;
    if (pos + id_len + 1 > n) return 0;
    pos += id_len;
    uint32_t n_sensors = p[pos++];
    for (uint32_t s = 0; s < n_sensors; s++) {
        if (pos + 3 > n) return 0;
        uint32_t name_len = p[pos + 2];
        pos += 3;
        if (pos + name_len > n) return 0;
        if (!utf8_valid(p + pos, name_len)) return 0;
        pos += name_len;
    }
    if (pos + 2 * (int64_t)n_neurons + 1 > n) return 0;
    for (uint32_t i = 0; i < n_neurons; i++, pos += 2)
        if (p[pos] >= n_sensors) return 0;
    uint32_t n_raw = p[pos++];
    if (pos + 6 * (int64_t)n_raw > n) return 0;
    for (uint32_t i = 0; i < n_raw; i++, pos += 6)
        if (p[pos] >= n_sensors) return 0;
    return pos == n;
}

/* MSB-first bit reader; acc holds n unread bits at its low end. */
typedef struct {
    const uint8_t *p, *end;
    uint64_t acc;
    int n;
} bitreader;

static inline int br_get(bitreader *br, int nbits, uint32_t *out) {
    while (br->n < nbits) {
        if (br->p >= br->end) return 0;
        br->acc = (br->acc << 8) | *br->p++;
        br->n += 8;
    }
    br->n -= nbits;
    *out = (uint32_t)(br->acc >> br->n) & (uint32_t)((1ull << nbits) - 1);
    br->acc &= (br->n ? ((1ull << br->n) - 1) : 0);
    return 1;
}

static inline int br_rice(bitreader *br, int k, uint32_t vmax, uint32_t *out) {
    uint32_t qmax = vmax >> k, q = 0, bit, low;
    while (q < qmax) {
        if (!br_get(br, 1, &bit)) return 0;
        if (!bit) break;
        q++;
    }
    if (!br_get(br, k, &low)) return 0;
    uint32_t v = (q << k) | low;
    if (v > vmax) return 0;
    *out = v;
    return 1;
}

static inline int gap_k(uint32_t gmax, uint32_t remaining) {
    uint32_t mean = gmax / (remaining + 1);
    int k = 0;
    while (mean > 1) { mean >>= 1; k++; }
    return k;
}

/* Decode one SPIKES payload; append to the outputs from *cursor. 1 ok, 0 malformed,
 * 2 time went backwards (a restart), -1 out of capacity. Unless 1, *cursor is left as it
 * was. */
static int decode_spikes(const uint8_t *p, int64_t n, uint32_t seq, nh_session *s,
                         int32_t *session, int32_t *neuron, int64_t *tick, int64_t capacity,
                         int64_t *cursor) {
    if (n < 3) return 0;
    uint32_t t0 = le16(p);
    bitreader br = {p + 2, p + n, 0, 0};
    uint32_t kc, flag, first = 0, count = (uint32_t)s->n_neurons;
    uint32_t window = (uint32_t)s->window;
    if (!br_get(&br, NH_COUNT_K_BITS, &kc) || !br_get(&br, 1, &flag)) return 0;
    if (flag) {
        if (!br_get(&br, NH_SUBSET_FIELD_BITS, &first) || !br_get(&br, NH_SUBSET_FIELD_BITS, &count))
            return 0;
        if (first + count > (uint32_t)s->n_neurons) return 0;
    }
    int64_t base = unwrap(s->tick, t0, NH_TIME_MODULO);
    int64_t c = *cursor;
    for (uint32_t i = first; i < first + count; i++) {
        uint32_t m;
        if (!br_rice(&br, (int)kc, window, &m)) return 0;
        int64_t prev = -1;
        for (uint32_t j = 0; j < m; j++) {
            uint32_t gmax = (uint32_t)(window - prev - 1 - (m - j)), gap = 0;
            if (gmax && !br_rice(&br, gap_k(gmax, m - j), gmax, &gap)) return 0;
            prev += gap + 1;
            if (c >= capacity) return -1;
            session[c] = s->session_index;
            neuron[c] = (int32_t)i;
            tick[c] = base + prev;
            c++;
        }
    }
    if (br.p != br.end || br.n >= 8 || br.acc != 0) return 0;
    if (s->have_window) { /* a window this session cannot have (session.py _impossible_window) */
        if (base < s->last_window) return 2; /* restart: spikes not taken */
        if (s->spikes_seq >= 0) {
            int64_t frames = ((int64_t)seq - s->spikes_seq) % NH_SEQ_MODULO;
            if (frames < 0) frames += NH_SEQ_MODULO;
            if (base - s->last_window > frames * window) return 2;
        }
    }
    s->tick = base;
    s->have_window = 1;
    s->last_window = base;
    s->spikes_seq = (int32_t)seq;
    *cursor = c;
    return 1;
}

static int32_t track_seq(nh_session *s, nh_counters *c, uint32_t seq) {
    int32_t gap = 0;
    if (s->expected_seq >= 0) {
        gap = ((int32_t)seq - s->expected_seq) % NH_SEQ_MODULO;
        if (gap < 0) gap += NH_SEQ_MODULO;
        if (gap) { c->sequence_gaps++; c->frames_lost += gap; }
    }
    s->expected_seq = (int32_t)((seq + 1) % NH_SEQ_MODULO);
    return gap;
}

static void unchecked(nh_session *s, uint32_t seq, int32_t gap) {
    if (s->n_unchecked == NH_UNCHECKED_MAX) {
        memmove(s->unchecked_seq, s->unchecked_seq + 1, (NH_UNCHECKED_MAX - 1) * sizeof(int32_t));
        memmove(s->unchecked_gap, s->unchecked_gap + 1, (NH_UNCHECKED_MAX - 1) * sizeof(int32_t));
        s->n_unchecked--;
    }
    s->unchecked_seq[s->n_unchecked] = (int32_t)seq;
    s->unchecked_gap[s->n_unchecked] = gap;
    s->n_unchecked++;
}

/* A session that began at seq 0 shows first in the frame with this seq, charged this gap
 * against the session before (see session.py _began_at_zero): its frames seen so far are
 * this one and the unchecked ones before it whose seqs rise to it. Their gaps are withdrawn;
 * the seqs missing below this one are charged. */
static void began_at_zero(nh_session *s, nh_counters *c, uint32_t seq, int32_t gap) {
    int first = s->n_unchecked;
    int32_t next = (int32_t)seq;
    while (first > 0 && s->unchecked_seq[first - 1] < next) next = s->unchecked_seq[--first];
    int32_t expected = 0;
    for (int k = first; k <= s->n_unchecked; k++) {
        int32_t frame_seq = k < s->n_unchecked ? s->unchecked_seq[k] : (int32_t)seq;
        int32_t frame_gap = k < s->n_unchecked ? s->unchecked_gap[k] : gap;
        if (frame_gap) { c->sequence_gaps--; c->frames_lost -= frame_gap; }
        if (frame_seq != expected) { c->sequence_gaps++; c->frames_lost += frame_seq - expected; }
        expected = frame_seq + 1;
    }
    s->n_unchecked = 0;
}

/* Time went backwards, or a SESSION of an unknown layout named a new session: a session
 * whose HELLO was lost has begun. Wait for its HELLO. id: the new session's, or -1. */
static void restarted(nh_session *s, nh_counters *c, uint32_t seq, int32_t gap, int32_t id) {
    began_at_zero(s, c, seq, gap);
    s->have_hello = 0;
    s->unannounced = 1;
    s->known_id = id;
}

/* A HELLO, or a SESSION standing for one, parsed (session.py _announced). p: the first
 * HELLO_PARAMETERS_SIZE bytes, which HELLO and SESSION share; runs: where the HELLO giving
 * the layout and the SESSION (-1 for none) lie in data. 0, or -2 out of capacity. */
static int announced(nh_session *s, nh_counters *c, uint32_t seq, const uint8_t *p,
                     const int64_t runs[4], int64_t *hello_runs, int64_t hello_capacity) {
    uint32_t sid = le16(p);
    if (!s->have_hello || sid != s->session_id) {
        if (s->session_index + 1 >= hello_capacity) return -2;
        if (s->unannounced && (s->known_id < 0 || (uint32_t)s->known_id == sid)) {
            track_seq(s, c, seq);
        } else if (s->unannounced || c->sessions) {
            began_at_zero(s, c, seq, track_seq(s, c, seq));
        } else {
            s->expected_seq = (int32_t)((seq + 1) % NH_SEQ_MODULO);
        }
        s->unannounced = 0;
        c->sessions++;
        s->session_index++;
        memcpy(hello_runs + 4 * s->session_index, runs, 4 * sizeof(int64_t));
        s->tick = le32(p + 2);
        s->have_window = 0;
    } else {
        track_seq(s, c, seq);
        s->tick = unwrap(s->tick, le32(p + 2), 1ll << 32);
    }
    s->n_unchecked = 0;
    s->spikes_seq = -1;
    s->have_hello = 1;
    s->session_id = sid;
    s->known_id = (int32_t)sid;
    s->window = (int32_t)le16(p + 10);
    s->n_neurons = (int32_t)le16(p + 12);
    return 0;
}

static int session_valid(const uint8_t *p, int64_t n) {
    if (n != NH_SESSION_SIZE) return 0;
    uint32_t window = le16(p + 10);
    return le32(p + 6) != 0 && window != 0 && window <= NH_MAX_WINDOW_TICKS;
}

static int payload_valid(int type, const uint8_t *p, int64_t n) {
    switch (type) {
    case NH_STATUS: return n >= NH_STATUS_FIXED_SIZE && n - NH_STATUS_FIXED_SIZE == 3 * (int64_t)p[NH_STATUS_FIXED_SIZE - 1];
    case NH_RAW: return n >= 4 && n - 4 == (int64_t)p[2] * (2 + 2 * (int64_t)p[3]);
    case NH_ACK:
        if (n < 3) return 0;
        if (p[1] == NH_CMD_PING && p[2] == NH_ACK_OK) return n == 11;
        return n == 3;
    case NH_COMMAND: return n >= 1 && nh_command_arg_size[p[0]] >= 0 && n - 1 == nh_command_arg_size[p[0]];
    }
    return 0;
}

/* Returns the number of spikes, -1 when `capacity` spikes do not suffice, -2 when
 * `hello_capacity` sessions do not. hello_runs[4 k .. 4 k + 3]: start and end offset in
 * data of the run holding the HELLO that gave session k its layout, and of the run holding
 * the SESSION frame that opened it (-1, -1 when the HELLO did), for the caller to parse. */
int64_t nh_decode_log(const uint8_t *data, int64_t n, int32_t *session, int32_t *neuron,
                      int64_t *tick, int64_t capacity, int64_t *hello_runs,
                      int64_t hello_capacity, nh_counters *c) {
    uint8_t body[NH_MAX_ENCODED];  /* reentrant: nothing static */
    uint16_t crc_table[256];
    crc_init(crc_table);
    memset(c, 0, sizeof *c);
    nh_session s = {0};
    s.expected_seq = -1;
    s.session_index = -1;
    s.known_id = -1;
    s.spikes_seq = -1;
    int64_t cursor = 0, i = 0;
    while (i < n) {
        const uint8_t *hit = memchr(data + i, 0, (size_t)(n - i));
        if (!hit) {
            int64_t len = n - i;
            if (len > NH_MAX_ENCODED) c->bytes_discarded += len;
            else c->pending_bytes = len;
            break;
        }
        int64_t j = hit - data, len = j - i;
        const uint8_t *run = data + i;
        int64_t run_start = i;
        i = j + 1;
        if (len == 0) continue;
        if (len > NH_MAX_ENCODED) {
            c->oversize_frames++; c->resyncs++; c->bytes_discarded += len;
            continue;
        }
        int64_t size = cobs_decode(run, len, body);
        if (size < 0) { c->cobs_errors++; c->resyncs++; c->bytes_discarded += len; continue; }
        if (size < NH_HEADER_SIZE + NH_CRC_SIZE) {
            c->short_frames++; c->resyncs++; c->bytes_discarded += len; continue;
        }
        if (size > NH_MAX_BODY) {
            c->oversize_frames++; c->resyncs++; c->bytes_discarded += len; continue;
        }
        int64_t end = size - NH_CRC_SIZE;
        if (crc16(crc_table, body, end, 0xFFFF) != le16(body + end)) {
            c->crc_errors++; c->resyncs++; c->bytes_discarded += len; continue;
        }
        if ((body[0] >> 4) != NH_PROTOCOL_VERSION) {
            c->version_errors++; c->resyncs++; c->bytes_discarded += len; continue;
        }
        c->frames_ok++;
        int type = body[0] & 0x0F;
        uint32_t seq = body[1];
        const uint8_t *p = body + NH_HEADER_SIZE;
        int64_t plen = end - NH_HEADER_SIZE;
        if (type == NH_HELLO || type == NH_SESSION) {
            int valid = type == NH_HELLO ? hello_valid(p, plen) : session_valid(p, plen);
            if (!valid) {
                c->malformed++;
                unchecked(&s, seq, track_seq(&s, c, seq));
                continue;
            }
            c->by_type[type]++;
            int64_t runs[4] = {run_start, j, -1, -1};
            if (type == NH_HELLO) {
                uint16_t crc = crc16(crc_table, p + NH_HELLO_PARAMETERS_SIZE,
                                     NH_HELLO_RATE_OFFSET - NH_HELLO_PARAMETERS_SIZE, 0xFFFF);
                s.layout_crc = crc16(crc_table, p + NH_HELLO_RATE_OFFSET + 4,
                                     plen - NH_HELLO_RATE_OFFSET - 4, crc);
                s.layout_neurons = (int32_t)le16(p + 12);
                s.layout_run[0] = run_start;
                s.layout_run[1] = j;
                s.have_layout = 1;
            } else if (s.have_layout && le16(p + 18) == s.layout_crc &&
                       (int32_t)le16(p + 12) == s.layout_neurons) {
                runs[0] = s.layout_run[0];
                runs[1] = s.layout_run[1];
                runs[2] = run_start;
                runs[3] = j;
            } else { /* a layout not held: the session's frames wait for its HELLO */
                int32_t gap = track_seq(&s, c, seq);
                int32_t sid = (int32_t)le16(p);
                if (s.known_id >= 0 && sid != s.known_id) {
                    restarted(&s, c, seq, gap, sid);
                } else {
                    if (!s.have_hello) s.unannounced = 1;
                    s.known_id = sid;
                    unchecked(&s, seq, gap);
                }
                continue;
            }
            if (announced(&s, c, seq, p, runs, hello_runs, hello_capacity) < 0) return -2;
            continue;
        }
        int32_t gap = track_seq(&s, c, seq);
        if (type > NH_SESSION) { c->unknown_types++; unchecked(&s, seq, gap); continue; }
        if (type == NH_SPIKES) {
            if (!s.have_hello) {
                c->spike_frames_without_session++;
                unchecked(&s, seq, gap);
                continue;
            }
            int64_t before = cursor;
            int r = decode_spikes(p, plen, seq, &s, session, neuron, tick, capacity, &cursor);
            if (r < 0) return -1;
            if (r == 0) { c->malformed++; unchecked(&s, seq, gap); continue; }
            if (r == 2) {
                restarted(&s, c, seq, gap, -1);
                c->spike_frames_without_session++;
                continue;
            }
            s.n_unchecked = 0;
            c->by_type[NH_SPIKES]++;
            c->spikes += cursor - before;
            continue;
        }
        if (!payload_valid(type, p, plen)) { c->malformed++; unchecked(&s, seq, gap); continue; }
        c->by_type[type]++;
        if (type == NH_STATUS && s.have_hello) {
            int64_t now = unwrap(s.tick, le32(p), 1ll << 32);
            if (s.have_window && now < s.last_window) restarted(&s, c, seq, gap, -1);
            else { s.n_unchecked = 0; s.tick = now; s.spikes_seq = -1; }
        } else {
            unchecked(&s, seq, gap);
        }
    }
    return cursor;
}
