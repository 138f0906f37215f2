// TLS and mutual TLS between the client library and a real server, with certificates made by
// Debian's openssl at test time; the rules that keep a reachable server from running without
// authentication.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <string>

#include "../server/test_support.h"
#include "vlmhrl/client/client.h"

namespace vlmhrl {
namespace {

using testing::temp_dir;
using testing::test_config;

// A CA, a server certificate for 127.0.0.1 and a client certificate, all signed by the CA.
class Certificates {
 public:
  explicit Certificates(const std::filesystem::path& dir) : dir_(dir) {
    write("server.ext", "subjectAltName=IP:127.0.0.1,DNS:localhost\n");
    write("client.ext", "extendedKeyUsage=clientAuth\n");
    const std::string key = " -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
    run("req -x509" + key + " -keyout ca.key -out ca.pem -days 2 -subj /CN=vlmhrl-test-ca");
    for (const std::string who : {"server", "client"}) {
      run("req" + key + " -keyout " + who + ".key -out " + who + ".csr -subj /CN=" + who);
      run("x509 -req -in " + who + ".csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 2 -out " +
          who + ".pem -extfile " + who + ".ext");
    }
  }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }

 private:
  void write(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
  }
  void run(const std::string& args) {
    const std::string cmd = "cd '" + dir_.string() + "' && openssl " + args + " >/dev/null 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  }
  std::filesystem::path dir_;
};

grpc::Status info(const client::ClientOptions& o) {
  client::Client c(o);
  v1::ServerInfo out;
  return c.info(&out);
}

class TlsTest : public ::testing::Test {
 protected:
  std::filesystem::path dir = temp_dir("tls");
  Certificates certs{dir};
  void TearDown() override { std::filesystem::remove_all(dir); }
  client::ClientOptions options(int port) const {
    client::ClientOptions o;
    o.target = "127.0.0.1:" + std::to_string(port);
    o.timeout = std::chrono::milliseconds(3000);
    return o;
  }
};

TEST_F(TlsTest, ServerCertificateIsVerifiedAndPlaintextRefused) {
  server::ServerConfig config = test_config(dir);
  config.tls_cert_file = certs.path("server.pem");
  config.tls_key_file = certs.path("server.key");
  testing::Running r(config);
  client::ClientOptions tls = options(r.server->port());
  tls.tls = true;
  tls.ca_file = certs.path("ca.pem");
  const grpc::Status ok = info(tls);
  EXPECT_TRUE(ok.ok()) << ok.error_message();
  EXPECT_FALSE(info(options(r.server->port())).ok()) << "a plaintext client got through";
  client::ClientOptions wrong_ca = tls;
  wrong_ca.ca_file = certs.path("client.pem");  // not the CA: the server is not trusted
  EXPECT_FALSE(info(wrong_ca).ok());
}

TEST_F(TlsTest, MutualTlsRequiresAClientCertificate) {
  server::ServerConfig config = test_config(dir);
  config.tls_cert_file = certs.path("server.pem");
  config.tls_key_file = certs.path("server.key");
  config.tls_client_ca_file = certs.path("ca.pem");
  testing::Running r(config);
  client::ClientOptions tls = options(r.server->port());
  tls.tls = true;
  tls.ca_file = certs.path("ca.pem");
  EXPECT_FALSE(info(tls).ok()) << "a client without a certificate got through";
  tls.cert_file = certs.path("client.pem");
  tls.key_file = certs.path("client.key");
  const grpc::Status ok = info(tls);
  EXPECT_TRUE(ok.ok()) << ok.error_message();
}

TEST_F(TlsTest, ClientTlsOptionsAreChecked) {
  client::ClientOptions o;
  o.ca_file = certs.path("ca.pem");
  EXPECT_THROW(client::channel_credentials(o), std::invalid_argument);  // --ca without --tls
  o.tls = true;
  o.cert_file = certs.path("client.pem");
  EXPECT_THROW(client::channel_credentials(o), std::invalid_argument);  // --cert without --key
  o.key_file = certs.path("client.key");
  EXPECT_NO_THROW(client::channel_credentials(o));
  o.ca_file = (dir / "missing.pem").string();
  try {
    client::channel_credentials(o);
    ADD_FAILURE() << "a missing CA file was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("missing.pem"), std::string::npos) << e.what();
  }
}

TEST(ServerAuth, AReachableAddressNeedsATokenOrAnExplicitOptOut) {
  EXPECT_TRUE(server::is_loopback_address("127.0.0.1:50051"));
  EXPECT_TRUE(server::is_loopback_address("localhost:1"));
  EXPECT_TRUE(server::is_loopback_address("[::1]:50051"));
  EXPECT_TRUE(server::is_loopback_address("unix:/tmp/vlmhrl.sock"));
  EXPECT_FALSE(server::is_loopback_address("0.0.0.0:50051"));
  EXPECT_FALSE(server::is_loopback_address("[::]:50051"));
  EXPECT_FALSE(server::is_loopback_address("10.1.2.3:50051"));

  server::ServerConfig c = server::default_config();
  c.listen = "0.0.0.0:50051";
  try {
    server::validate_config(c);
    ADD_FAILURE() << "a reachable server without a token was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("insecure_no_auth"), std::string::npos) << e.what();
  }
  c.insecure_no_auth = true;
  EXPECT_NO_THROW(server::validate_config(c));
  c.insecure_no_auth = false;
  c.admin_token = "t";
  EXPECT_NO_THROW(server::validate_config(c));
  c.tls_cert_file = "cert.pem";  // without its key
  EXPECT_THROW(server::validate_config(c), std::invalid_argument);
  EXPECT_EQ(server::config_to_json(c).find("\"t\""), std::string::npos) << "the token is shown";
}

}  // namespace
}  // namespace vlmhrl
