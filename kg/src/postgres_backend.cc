// The PostgreSQL backend (libpqxx): one CAGE store per database (or per schema, with
// `?options=-csearch_path%3Dname` in the URI). docs/knowledge-graph.md, "PostgreSQL".
//
// Tables: cage_meta (format, version, and `seq`, the number of the last commit — its row is the
// writer lock), terms (one typed column per kind), provenances, triples (primary key (s, p, o),
// indexes (p, o, s) and (o, s, p)), cage_commits (the change log), cage_models and
// cage_model_activations.
//
// Why the writer lock is `SELECT ... FROM cage_meta WHERE key = 'seq' FOR UPDATE`: a row lock
// is held to the end of the transaction and released by the server when the client dies (its
// connection closes, the transaction is rolled back), so a writer killed with -9 leaves
// neither a half batch nor a held lock; and it is per schema, like the store.
// Why rows go in as arrays (INSERT ... SELECT FROM unnest($1::int[], ...)): one statement and
// one round trip per table, whatever the batch size.
// Why the change log holds packed rows: a reader catches up on a commit with one row read,
// and since seq is assigned under the lock, a snapshot holds a prefix of the commits.
#include <pqxx/pqxx>

#include <charconv>
#include <cmath>
#include <cstring>
#include <mutex>
#include <optional>

#include "store_backend_internal.h"

namespace cage::kg::internal {
namespace {

constexpr int kPostgresFormatVersion = 1;
constexpr int kTriplesCommit = 0, kModelsCommit = 1;
// NOTIFY channel; the payload is the commit's number.
constexpr const char* kChannel = "cage_store";

const char kCreateTables[] = R"sql(
CREATE TABLE IF NOT EXISTS cage_meta(key text PRIMARY KEY, value text NOT NULL);
CREATE TABLE IF NOT EXISTS terms(id integer PRIMARY KEY, kind smallint NOT NULL, text_value text,
  int_value bigint, real_value double precision, vector_value bytea);
CREATE INDEX IF NOT EXISTS terms_by_text ON terms USING hash (text_value);
CREATE TABLE IF NOT EXISTS provenances(id integer PRIMARY KEY, origin smallint NOT NULL, source text NOT NULL);
CREATE TABLE IF NOT EXISTS triples(s integer NOT NULL, p integer NOT NULL, o integer NOT NULL,
  prov integer NOT NULL, PRIMARY KEY (s, p, o));
CREATE INDEX IF NOT EXISTS triples_pos ON triples(p, o, s);
CREATE INDEX IF NOT EXISTS triples_osp ON triples(o, s, p);
CREATE TABLE IF NOT EXISTS cage_commits(seq bigint PRIMARY KEY, kind smallint NOT NULL, added bytea,
  removed bytea, committed_at timestamptz NOT NULL DEFAULT now());
CREATE TABLE IF NOT EXISTS cage_models(id text PRIMARY KEY, created_ms bigint NOT NULL,
  description text NOT NULL, size bigint NOT NULL, content bytea NOT NULL);
CREATE TABLE IF NOT EXISTS cage_model_activations(seq bigserial PRIMARY KEY,
  id text NOT NULL REFERENCES cage_models(id), at_ms bigint NOT NULL, activated_by text NOT NULL);
)sql";

// ---- Values in and out -----------------------------------------------------------------------

template <typename Int>
bool ParseInt(const pqxx::field& f, Int* out) {
  const char* s = f.c_str();
  const char* end = s + f.size();
  auto [p, ec] = std::from_chars(s, end, *out);
  return ec == std::errc() && p == end;
}

bool ParseDouble(const pqxx::field& f, double* out) {
  const std::string_view s(f.c_str(), f.size());
  if (s == "NaN") { *out = std::nan(""); return true; }
  if (s == "Infinity") { *out = HUGE_VAL; return true; }
  if (s == "-Infinity") { *out = -HUGE_VAL; return true; }
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  return ec == std::errc() && p == s.data() + s.size();
}

std::string Bytes(const pqxx::field& f) {
  const pqxx::binarystring b(f);
  return b.str();
}

// Array literals for unnest(): "{1,2,NULL}", text elements quoted.
class ArrayLiteral {
 public:
  ArrayLiteral() { text_ = "{"; }
  void Int(int64_t v) {
    Sep();
    char buf[24];
    auto r = std::to_chars(buf, buf + sizeof buf, v);
    text_.append(buf, r.ptr);
  }
  void Real(double v) {
    Sep();
    if (std::isnan(v)) { text_ += "NaN"; return; }
    if (std::isinf(v)) { text_ += v > 0 ? "Infinity" : "-Infinity"; return; }
    char buf[32];
    auto r = std::to_chars(buf, buf + sizeof buf, v);  // shortest form that reads back exactly
    text_.append(buf, r.ptr);
  }
  void Text(std::string_view v) {
    Sep();
    text_ += '"';
    for (char c : v) {
      if (c == '"' || c == '\\') text_ += '\\';
      text_ += c;
    }
    text_ += '"';
  }
  void Bytea(std::string_view v) {  // hex form "\x0a1b", its backslash escaped for the array
    Sep();
    static const char kHex[] = "0123456789abcdef";
    text_ += "\"\\\\x";
    for (unsigned char c : v) {
      text_ += kHex[c >> 4];
      text_ += kHex[c & 15];
    }
    text_ += '"';
  }
  void Null() {
    Sep();
    text_ += "NULL";
  }
  std::string Done() {
    text_ += '}';
    return std::move(text_);
  }

 private:
  void Sep() {
    if (text_.size() > 1) text_ += ',';
  }
  std::string text_;
};

std::string_view VectorBytes(const Term& t) {
  return {reinterpret_cast<const char*>(t.vector().data()), t.vector().size() * sizeof(float)};
}

pqxx::binarystring Blob(const std::string& bytes) { return pqxx::binarystring(bytes.data(), bytes.size()); }

}  // namespace

class PostgresBackend : public StoreBackend {
 public:
  explicit PostgresBackend(const StoreOptions& options) : options_(options), where_(RedactLocation(options.path)) {}
  ~PostgresBackend() override { AbortWrite(); }

  Status Open();
  Status Load(StoreIndex& index) override;
  StatusOr<StoreChanges> ReadChanges(const StoreIndex& index) override;
  Status BeginWrite() override;
  Status Commit(const StoreIndex& index, const PreparedBatch& batch) override;
  void AbortWrite() override;
  StatusOr<bool> WaitForChange(std::chrono::milliseconds timeout) override;
  StatusOr<StoredModel> PutModel(std::string_view content, const StoredModelInfo& info) override;
  StatusOr<std::string> ReadModel(std::string_view id) override;
  StatusOr<std::vector<StoredModel>> ListModels() override;
  Status ActivateModel(std::string_view id, std::string_view by) override;

 private:
  // Runs `body`, turning libpqxx's exceptions into a Status naming the store and `what`.
  Status Guard(const std::string& what, const std::function<Status()>& body);
  Status Failed(const std::string& what, const std::exception& e);
  // Everything after seq_ as `tx` sees it (a snapshot, or the writer's transaction).
  StatusOr<StoreChanges> ReadChangesIn(pqxx::transaction_base& tx, const StoreIndex& index);
  Status ReadTerms(pqxx::transaction_base& tx, uint32_t from, std::vector<Term>* out);
  Status ReadProvenances(pqxx::transaction_base& tx, uint32_t from, std::vector<Provenance>* out);
  // In the caller's write transaction, after locking: the next commit number, logged, noted.
  uint64_t LogCommit(pqxx::transaction_base& tx, uint64_t locked_seq, int kind, const IndexChange* change);
  static uint64_t LockSeq(pqxx::transaction_base& tx);
  StatusOr<std::vector<StoredModel>> ListModelsIn(pqxx::transaction_base& tx);

  class Listener : public pqxx::notification_receiver {
   public:
    Listener(pqxx::connection_base& c, std::atomic<uint64_t>* newest)
        : pqxx::notification_receiver(c, kChannel), newest_(newest) {}
    void operator()(const std::string& payload, int) override {
      uint64_t seq = 0;
      std::from_chars(payload.data(), payload.data() + payload.size(), seq);
      if (seq > newest_->load()) newest_->store(seq);
    }

   private:
    std::atomic<uint64_t>* newest_;
  };

  StoreOptions options_;
  std::string where_;  // the URI without its password, for messages
  std::unique_ptr<pqxx::connection> conn_;
  std::unique_ptr<pqxx::work> write_;  // between BeginWrite and Commit / AbortWrite
  uint64_t locked_seq_ = 0;
  // WaitForChange's own connection and what its notifications said.
  std::mutex listen_mutex_;
  std::unique_ptr<pqxx::connection> listen_conn_;
  std::unique_ptr<Listener> listener_;
  std::atomic<uint64_t> newest_notified_{0};
};

Status PostgresBackend::Failed(const std::string& what, const std::exception& e) {
  std::string message = e.what();
  while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) message.pop_back();
  const std::string head = where_ + ": " + what + ": ";
  if (dynamic_cast<const pqxx::broken_connection*>(&e)) {
    if (message.find("does not exist") != std::string::npos)
      return NotFoundError(head + message + " (create the database first, e.g. `createdb NAME`)");
    return UnavailableError(head + "cannot reach the PostgreSQL server: " + message);
  }
  if (dynamic_cast<const pqxx::in_doubt_error*>(&e))
    return UnavailableError(head + "the connection was lost while committing; the next read tells whether it was: " + message);
  if (const auto* sql = dynamic_cast<const pqxx::sql_error*>(&e)) {
    const std::string state = sql->sqlstate();
    if (state.rfind("08", 0) == 0 || state.rfind("57P", 0) == 0) return UnavailableError(head + message);
    if (state == "42501") return FailedPreconditionError(head + "permission denied: " + message);
    if (state == "25006") return FailedPreconditionError(head + "the store is read-only: " + message);
  }
  return IoError(head + message);
}

Status PostgresBackend::Guard(const std::string& what, const std::function<Status()>& body) {
  try {
    return body();
  } catch (const std::exception& e) {
    return Failed(what, e);
  }
}

Status PostgresBackend::Open() {
  return Guard("cannot open the store", [&]() -> Status {
    conn_ = std::make_unique<pqxx::connection>(options_.path);
    if (options_.read_only) conn_->set_variable("default_transaction_read_only", "on");
    {
      pqxx::work tx(*conn_);
      const bool has_meta = !tx.exec("SELECT 1 FROM pg_tables WHERE tablename = 'cage_meta' AND schemaname = current_schema()").empty();
      if (!has_meta) {
        if (options_.read_only)
          return NotFoundError("no CAGE store in " + where_ + " (create one with `cage graph import --store '" + where_ + "' ...`)");
        // Two processes creating the store at once: the second waits, then finds it there.
        tx.exec("SELECT pg_advisory_xact_lock(hashtext('cage-kg-create'))");
        const bool foreign = !tx.exec("SELECT 1 FROM pg_tables WHERE schemaname = current_schema() AND tablename IN "
                                      "('terms', 'provenances', 'triples') AND NOT EXISTS (SELECT 1 FROM pg_tables WHERE "
                                      "tablename = 'cage_meta' AND schemaname = current_schema())")
                                  .empty();
        if (foreign)
          return FailedPreconditionError(where_ + " already has tables named terms, provenances or triples that are not a CAGE "
                                         "store's; use another database, or a schema of its own (?options=-csearch_path%3Dcage)");
        tx.exec(kCreateTables);
        tx.exec_params("INSERT INTO cage_meta VALUES ('format', 'cage-kg'), ('version', $1), ('seq', '0') ON CONFLICT DO NOTHING",
                       std::to_string(kPostgresFormatVersion));
      }
      const pqxx::result meta = tx.exec("SELECT key, value FROM cage_meta WHERE key IN ('format', 'version', 'seq')");
      std::string format, version, seq;
      for (const auto& row : meta) {
        const std::string key = row[0].c_str();
        (key == "format" ? format : key == "version" ? version : seq) = row[1].c_str();
      }
      if (format != "cage-kg" || seq.empty())
        return DataLossError(where_ + ": cage_meta does not describe a CAGE store (format '" + format + "')");
      if (version != std::to_string(kPostgresFormatVersion))
        return FailedPreconditionError(where_ + ": store format version " + version + ", this build reads version " +
                                       std::to_string(kPostgresFormatVersion));
      tx.commit();
    }
    return Status::Ok();
  });
}

Status PostgresBackend::ReadTerms(pqxx::transaction_base& tx, uint32_t from, std::vector<Term>* out) {
  const pqxx::result rows = tx.exec_params(
      "SELECT id, kind, text_value, int_value, real_value, vector_value FROM terms WHERE id >= $1 ORDER BY id",
      static_cast<int64_t>(from));
  out->reserve(out->size() + rows.size());
  for (const auto& row : rows) {
    int64_t id = 0;
    int kind = -1;
    const int64_t expected = static_cast<int64_t>(from) + static_cast<int64_t>(out->size());
    if (!ParseInt(row[0], &id) || id != expected)
      return DataLossError(where_ + " is damaged: term " + std::to_string(expected) + " is missing (term ids are not dense)");
    ParseInt(row[1], &kind);
    auto bad = [&] { return DataLossError(where_ + " is damaged: term " + std::to_string(id) + " has no value of its kind"); };
    switch (static_cast<TermKind>(kind)) {
      case TermKind::kIri:
      case TermKind::kString: {
        if (row[2].is_null()) return bad();
        std::string text(row[2].c_str(), row[2].size());
        out->push_back(kind == static_cast<int>(TermKind::kIri) ? Term::Iri(std::move(text)) : Term::String(std::move(text)));
        break;
      }
      case TermKind::kInteger: {
        int64_t v;
        if (row[3].is_null() || !ParseInt(row[3], &v)) return bad();
        out->push_back(Term::Integer(v));
        break;
      }
      case TermKind::kDouble: {
        double v;
        if (row[4].is_null() || !ParseDouble(row[4], &v)) return bad();
        out->push_back(Term::Double(v));
        break;
      }
      case TermKind::kFloatVector: {
        if (row[5].is_null()) return bad();
        const std::string bytes = Bytes(row[5]);
        if (bytes.size() % sizeof(float)) return DataLossError(where_ + " is damaged: float vector term " + std::to_string(id) + " is truncated");
        std::vector<float> v(bytes.size() / sizeof(float));
        if (!bytes.empty()) std::memcpy(v.data(), bytes.data(), bytes.size());
        out->push_back(Term::FloatVector(std::move(v)));
        break;
      }
      default: return DataLossError(where_ + " is damaged: term " + std::to_string(id) + " has unknown kind " + row[1].c_str());
    }
  }
  return Status::Ok();
}

Status PostgresBackend::ReadProvenances(pqxx::transaction_base& tx, uint32_t from, std::vector<Provenance>* out) {
  const pqxx::result rows =
      tx.exec_params("SELECT id, origin, source FROM provenances WHERE id >= $1 ORDER BY id", static_cast<int64_t>(from));
  for (const auto& row : rows) {
    int64_t id = 0;
    int origin = 0;
    const int64_t expected = static_cast<int64_t>(from) + static_cast<int64_t>(out->size());
    if (!ParseInt(row[0], &id) || id != expected)
      return DataLossError(where_ + " is damaged: provenance " + std::to_string(expected) + " is missing (ids are not dense)");
    ParseInt(row[1], &origin);
    out->push_back({origin ? Origin::kInferred : Origin::kAsserted, std::string(row[2].c_str(), row[2].size())});
  }
  return Status::Ok();
}

Status PostgresBackend::Load(StoreIndex& index) {
  return Guard("cannot load the store", [&]() -> Status {
    // One snapshot of everything (or, under BeginWrite, the writer's own view).
    std::unique_ptr<pqxx::transaction_base> own;
    if (!write_) own = std::make_unique<pqxx::transaction<pqxx::repeatable_read, pqxx::read_only>>(*conn_);
    pqxx::transaction_base& tx = write_ ? static_cast<pqxx::transaction_base&>(*write_) : *own;
    uint64_t seq = 0;
    {
      const pqxx::result r = tx.exec("SELECT value FROM cage_meta WHERE key = 'seq'");
      if (r.empty() || !ParseInt(r[0][0], &seq)) return DataLossError(where_ + ": cage_meta has no commit number");
    }
    std::vector<Term> terms;
    CAGE_RETURN_IF_ERROR(ReadTerms(tx, 0, &terms));
    index.ReserveTerms(terms.size());
    for (Term& t : terms) index.LoadTerm(std::move(t));
    terms = {};
    std::vector<Provenance> provenances;
    CAGE_RETURN_IF_ERROR(ReadProvenances(tx, 0, &provenances));
    for (Provenance& p : provenances) index.AppendProvenance(std::move(p));
    const pqxx::result rows = tx.exec("SELECT s, p, o, prov FROM triples");
    std::vector<Row4>& spo = index.mutable_spo();
    spo.reserve(rows.size());
    const uint32_t nt = static_cast<uint32_t>(index.terms().size()), np = static_cast<uint32_t>(index.provenances().size());
    for (const auto& row : rows) {
      Row4 r{};
      if (!ParseInt(row[0], &r.a) || !ParseInt(row[1], &r.b) || !ParseInt(row[2], &r.c) || !ParseInt(row[3], &r.prov) ||
          r.a >= nt || r.b >= nt || r.c >= nt || r.prov >= np)
        return DataLossError(where_ + " is damaged: the triple (" + row[0].c_str() + ", " + row[1].c_str() + ", " + row[2].c_str() +
                             ") with provenance " + row[3].c_str() + " refers to no term or provenance");
      spo.push_back(r);
    }
    index.FinishLoad();
    if (own) own->commit();
    seq_ = seq;
    return Status::Ok();
  });
}

StatusOr<StoreChanges> PostgresBackend::ReadChangesIn(pqxx::transaction_base& tx, const StoreIndex& index) {
  StoreChanges out;
  out.seq = seq_;
  uint64_t last = 0;
  {
    const pqxx::result r = tx.exec("SELECT value FROM cage_meta WHERE key = 'seq'");
    if (r.empty() || !ParseInt(r[0][0], &last)) return DataLossError(where_ + ": cage_meta has no commit number");
  }
  if (last == seq_) return out;
  out.seq = last;
  const pqxx::result log =
      tx.exec_params("SELECT seq, kind, added, removed FROM cage_commits WHERE seq > $1 ORDER BY seq", static_cast<int64_t>(seq_.load()));
  std::vector<LoggedCommit> commits;
  uint64_t expect = seq_ + 1;
  for (const auto& row : log) {
    uint64_t seq = 0;
    int kind = 0;
    ParseInt(row[0], &seq);
    ParseInt(row[1], &kind);
    if (seq != expect) {  // pruned: this reader is too far behind
      out.reload = true;
      return out;
    }
    ++expect;
    ++out.commits;
    if (kind == kModelsCommit) {
      out.models_changed = true;
      continue;
    }
    if (row[2].is_null()) {  // too large to log
      out.reload = true;
      return out;
    }
    LoggedCommit c;
    if (!DecodeRows(Bytes(row[2]), &c.added) || !DecodeRows(Bytes(row[3]), &c.removed))
      return DataLossError(where_ + " is damaged: change log entry " + std::to_string(seq) + " is not whole rows");
    commits.push_back(std::move(c));
  }
  if (expect != last + 1) {
    out.reload = true;
    return out;
  }
  std::vector<Term> terms;
  std::vector<Provenance> provenances;
  CAGE_RETURN_IF_ERROR(ReadTerms(tx, static_cast<uint32_t>(index.terms().size()), &terms));
  CAGE_RETURN_IF_ERROR(ReadProvenances(tx, static_cast<uint32_t>(index.provenances().size()), &provenances));
  out.change = CombineChanges(index, std::move(terms), std::move(provenances), commits);
  const uint32_t nt = static_cast<uint32_t>(index.terms().size() + out.change.new_terms.size());
  const uint32_t np = static_cast<uint32_t>(index.provenances().size() + out.change.new_provenances.size());
  for (const Row4& r : out.change.added)
    if (r.a >= nt || r.b >= nt || r.c >= nt || r.prov >= np)
      return DataLossError(where_ + " is damaged: the change log adds a triple that refers to no term or provenance");
  return out;
}

StatusOr<StoreChanges> PostgresBackend::ReadChanges(const StoreIndex& index) {
  StoreChanges out;
  CAGE_RETURN_IF_ERROR(Guard("cannot read what others committed", [&]() -> Status {
    if (write_) {
      CAGE_ASSIGN_OR_RETURN(out, ReadChangesIn(*write_, index));
    } else {
      pqxx::transaction<pqxx::repeatable_read, pqxx::read_only> tx(*conn_);
      CAGE_ASSIGN_OR_RETURN(out, ReadChangesIn(tx, index));
      tx.commit();
    }
    return Status::Ok();
  }));
  if (!out.reload) seq_ = out.seq;
  return out;
}

uint64_t PostgresBackend::LockSeq(pqxx::transaction_base& tx) {
  const pqxx::result r = tx.exec("SELECT value FROM cage_meta WHERE key = 'seq' FOR UPDATE");
  uint64_t seq = 0;
  if (!r.empty()) ParseInt(r[0][0], &seq);
  return seq;
}

Status PostgresBackend::BeginWrite() {
  if (options_.read_only) return FailedPreconditionError("store " + where_ + " is open read-only");
  return Guard("cannot begin a transaction", [&]() -> Status {
    write_ = std::make_unique<pqxx::work>(*conn_);
    locked_seq_ = LockSeq(*write_);  // the writer lock, to COMMIT or ROLLBACK
    return Status::Ok();
  });
}

void PostgresBackend::AbortWrite() {
  if (!write_) return;
  try {
    write_->abort();
  } catch (const std::exception&) {
    // The connection is gone: the server rolls the transaction back itself.
  }
  write_.reset();
}

uint64_t PostgresBackend::LogCommit(pqxx::transaction_base& tx, uint64_t locked_seq, int kind, const IndexChange* change) {
  const uint64_t seq = locked_seq + 1;
  if (change && change->added.size() + change->removed.size() <= kMaxLoggedRows) {
    tx.exec_params("INSERT INTO cage_commits(seq, kind, added, removed) VALUES ($1, $2, $3, $4)", static_cast<int64_t>(seq), kind,
                   Blob(EncodeRows(change->added)), Blob(EncodeRows(change->removed)));
  } else {
    tx.exec_params("INSERT INTO cage_commits(seq, kind) VALUES ($1, $2)", static_cast<int64_t>(seq), kind);
  }
  if (seq > kKeptCommits) tx.exec_params("DELETE FROM cage_commits WHERE seq <= $1", static_cast<int64_t>(seq - kKeptCommits));
  tx.exec_params("UPDATE cage_meta SET value = $1 WHERE key = 'seq'", std::to_string(seq));
  tx.exec_params("SELECT pg_notify($1, $2)", std::string(kChannel), std::to_string(seq));  // delivered at COMMIT
  return seq;
}

Status PostgresBackend::Commit(const StoreIndex& index, const PreparedBatch& batch) {
  if (!write_) return InternalError(where_ + ": Commit without BeginWrite");
  if (locked_seq_ != seq_) {
    AbortWrite();
    return InternalError(where_ + ": a batch prepared at commit " + std::to_string(seq_) + " while the store is at " +
                         std::to_string(locked_seq_));
  }
  const IndexChange& change = batch.change;
  Status s = Guard("cannot commit the batch", [&]() -> Status {
    pqxx::work& tx = *write_;
    if (!change.new_terms.empty()) {
      ArrayLiteral ids, kinds, texts, ints, reals, vectors;
      TermId id = batch.first_term;
      for (const Term& t : change.new_terms) {
        ids.Int(id++);
        kinds.Int(static_cast<int>(t.kind()));
        const bool text = t.kind() == TermKind::kIri || t.kind() == TermKind::kString;
        text ? texts.Text(t.text()) : texts.Null();
        t.kind() == TermKind::kInteger ? ints.Int(t.integer()) : ints.Null();
        t.kind() == TermKind::kDouble ? reals.Real(t.real()) : reals.Null();
        t.kind() == TermKind::kFloatVector ? vectors.Bytea(VectorBytes(t)) : vectors.Null();
      }
      tx.exec_params(
          "INSERT INTO terms(id, kind, text_value, int_value, real_value, vector_value) "
          "SELECT * FROM unnest($1::integer[], $2::smallint[], $3::text[], $4::bigint[], $5::float8[], $6::bytea[])",
          ids.Done(), kinds.Done(), texts.Done(), ints.Done(), reals.Done(), vectors.Done());
    }
    if (!change.new_provenances.empty()) {
      ArrayLiteral ids, origins, sources;
      uint32_t id = batch.first_provenance;
      for (const Provenance& p : change.new_provenances) {
        ids.Int(id++);
        origins.Int(static_cast<int>(p.origin));
        sources.Text(p.source);
      }
      tx.exec_params("INSERT INTO provenances(id, origin, source) SELECT * FROM unnest($1::integer[], $2::smallint[], $3::text[])",
                     ids.Done(), origins.Done(), sources.Done());
    }
    if (!change.removed.empty()) {
      ArrayLiteral s, p, o;
      for (const Row3& r : change.removed) { s.Int(r.a); p.Int(r.b); o.Int(r.c); }
      tx.exec_params("DELETE FROM triples t USING unnest($1::integer[], $2::integer[], $3::integer[]) AS r(s, p, o) "
                     "WHERE t.s = r.s AND t.p = r.p AND t.o = r.o",
                     s.Done(), p.Done(), o.Done());
    }
    if (!change.added.empty()) {
      ArrayLiteral s, p, o, prov;
      for (const Row4& r : change.added) { s.Int(r.a); p.Int(r.b); o.Int(r.c); prov.Int(r.prov); }
      tx.exec_params("INSERT INTO triples(s, p, o, prov) SELECT * FROM unnest($1::integer[], $2::integer[], $3::integer[], $4::integer[])",
                     s.Done(), p.Done(), o.Done(), prov.Done());
    }
    const uint64_t seq = LogCommit(tx, locked_seq_, kTriplesCommit, &change);
    tx.commit();
    write_.reset();
    seq_ = seq;
    return Status::Ok();
  });
  if (!s.ok()) AbortWrite();
  return s;
}

StatusOr<bool> PostgresBackend::WaitForChange(std::chrono::milliseconds timeout) {
  std::lock_guard lock(listen_mutex_);
  bool changed = false;
  Status s = Guard("cannot wait for changes", [&]() -> Status {
    if (!listen_conn_ || !listen_conn_->is_open()) {
      listener_.reset();
      listen_conn_ = std::make_unique<pqxx::connection>(options_.path);
      listener_ = std::make_unique<Listener>(*listen_conn_, &newest_notified_);
      // What was committed before LISTEN took effect sent its NOTIFY to nobody: ask once.
      pqxx::nontransaction tx(*listen_conn_);
      const pqxx::result r = tx.exec("SELECT value FROM cage_meta WHERE key = 'seq'");
      uint64_t seq = 0;
      if (!r.empty() && ParseInt(r[0][0], &seq) && seq > newest_notified_.load()) newest_notified_ = seq;
    }
    if (newest_notified_.load() > seq_.load()) {
      changed = true;
      return Status::Ok();
    }
    const auto us = std::chrono::duration_cast<std::chrono::microseconds>(timeout).count();
    listen_conn_->await_notification(static_cast<long>(us / 1000000), static_cast<long>(us % 1000000));
    changed = newest_notified_.load() > seq_.load();
    return Status::Ok();
  });
  if (!s.ok()) {
    listener_.reset();
    listen_conn_.reset();
    return s;
  }
  return changed;
}

// ---- Model versions -------------------------------------------------------------------------

StatusOr<std::vector<StoredModel>> PostgresBackend::ListModelsIn(pqxx::transaction_base& tx) {
  const pqxx::result rows = tx.exec(
      "SELECT m.id, m.created_ms, m.description, m.size, a.at_ms, a.activated_by,"
      " coalesce(a.seq = (SELECT max(seq) FROM cage_model_activations), false)"
      " FROM cage_models m"
      " LEFT JOIN (SELECT id, max(seq) AS seq FROM cage_model_activations GROUP BY id) last ON last.id = m.id"
      " LEFT JOIN cage_model_activations a ON a.seq = last.seq"
      " ORDER BY m.created_ms, m.id");
  std::vector<StoredModel> out;
  for (const auto& row : rows) {
    StoredModel v;
    v.id = row[0].c_str();
    ParseInt(row[1], &v.created_unix_ms);
    v.description = std::string(row[2].c_str(), row[2].size());
    ParseInt(row[3], &v.size_bytes);
    if (!row[4].is_null()) ParseInt(row[4], &v.activated_unix_ms);
    if (!row[5].is_null()) v.activated_by = row[5].c_str();
    v.active = std::string_view(row[6].c_str()) == "t";
    out.push_back(std::move(v));
  }
  return out;
}

StatusOr<std::vector<StoredModel>> PostgresBackend::ListModels() {
  std::vector<StoredModel> out;
  CAGE_RETURN_IF_ERROR(Guard("cannot list the models", [&]() -> Status {
    pqxx::read_transaction tx(*conn_);
    CAGE_ASSIGN_OR_RETURN(out, ListModelsIn(tx));
    return Status::Ok();
  }));
  return out;
}

StatusOr<StoredModel> PostgresBackend::PutModel(std::string_view content, const StoredModelInfo& info) {
  const std::string id = ModelId(content);
  std::optional<StoredModel> stored;
  CAGE_RETURN_IF_ERROR(Guard("cannot store the model", [&]() -> Status {
    pqxx::work tx(*conn_);
    const uint64_t locked = LockSeq(tx);
    tx.exec_params("INSERT INTO cage_models(id, created_ms, description, size, content) VALUES ($1, $2, $3, $4, $5) "
                   "ON CONFLICT (id) DO NOTHING",
                   id, info.created_unix_ms ? info.created_unix_ms : NowUnixMs(), info.description,
                   static_cast<int64_t>(content.size()), pqxx::binarystring(content.data(), content.size()));
    if (info.activate)
      tx.exec_params("INSERT INTO cage_model_activations(id, at_ms, activated_by) VALUES ($1, $2, $3)", id, NowUnixMs(), info.by);
    LogCommit(tx, locked, kModelsCommit, nullptr);
    CAGE_ASSIGN_OR_RETURN(std::vector<StoredModel> all, ListModelsIn(tx));
    tx.commit();
    for (StoredModel& v : all)
      if (v.id == id) stored = std::move(v);
    return Status::Ok();
  }));
  if (!stored) return InternalError(where_ + ": model " + id + " was stored but is not listed");
  return std::move(*stored);
}

StatusOr<std::string> PostgresBackend::ReadModel(std::string_view id) {
  std::optional<std::string> content;
  CAGE_RETURN_IF_ERROR(Guard("cannot read the model", [&]() -> Status {
    pqxx::read_transaction tx(*conn_);
    const pqxx::result r = tx.exec_params("SELECT content FROM cage_models WHERE id = $1", std::string(id));
    if (!r.empty()) content = Bytes(r[0][0]);
    return Status::Ok();
  }));
  if (!content) return NotFoundError("no model version " + std::string(id) + " in " + where_ + " (see `cage models`)");
  if (ModelId(*content) != id) return DataLossError(where_ + " is damaged: model " + std::string(id) + " no longer hashes to its id");
  return std::move(*content);
}

Status PostgresBackend::ActivateModel(std::string_view id, std::string_view by) {
  return Guard("cannot activate the model", [&]() -> Status {
    pqxx::work tx(*conn_);
    const uint64_t locked = LockSeq(tx);
    if (tx.exec_params("SELECT 1 FROM cage_models WHERE id = $1", std::string(id)).empty())
      return NotFoundError("no model version " + std::string(id) + " in " + where_ + " (see `cage models`)");
    tx.exec_params("INSERT INTO cage_model_activations(id, at_ms, activated_by) VALUES ($1, $2, $3)", std::string(id), NowUnixMs(),
                   std::string(by));
    LogCommit(tx, locked, kModelsCommit, nullptr);
    tx.commit();
    return Status::Ok();
  });
}

Status DropPostgresStore(std::string_view uri) {
  const std::string where = RedactLocation(uri);
  try {
    pqxx::connection c{std::string(uri)};
    pqxx::work tx(c);
    const bool has_meta =
        !tx.exec("SELECT 1 FROM pg_tables WHERE tablename = 'cage_meta' AND schemaname = current_schema()").empty();
    if (!has_meta) return Status::Ok();  // nothing to drop (a store's tables come with cage_meta)
    const pqxx::result format = tx.exec("SELECT value FROM cage_meta WHERE key = 'format'");
    if (format.empty() || std::string(format[0][0].c_str()) != "cage-kg")
      return FailedPreconditionError(where + ": cage_meta does not describe a CAGE store; nothing dropped");
    tx.exec("DROP TABLE cage_model_activations, cage_models, cage_commits, triples, provenances, terms, cage_meta");
    tx.commit();
    return Status::Ok();
  } catch (const pqxx::broken_connection& e) {
    return UnavailableError(where + ": cannot reach the PostgreSQL server: " + e.what());
  } catch (const std::exception& e) {
    return IoError(where + ": cannot drop the store: " + e.what());
  }
}

StatusOr<std::unique_ptr<StoreBackend>> OpenPostgresBackend(const StoreOptions& options) {
  auto backend = std::make_unique<PostgresBackend>(options);
  CAGE_RETURN_IF_ERROR(backend->Open());
  return std::unique_ptr<StoreBackend>(std::move(backend));
}

}  // namespace cage::kg::internal
