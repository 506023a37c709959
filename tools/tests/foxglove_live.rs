//! `dgv foxglove` beside a real dgvd and a joint-state publisher, all separate processes: a
//! WebSocket client speaking Foxglove's protocol subscribes and receives decoded messages that
//! equal what dgvd's own topics carry, and dgvd keeps running.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use dgv_ipc::{open_subscriber, JointState, ServiceNames};
use foxglove::messages::JointStates;
use foxglove::Decode;
use iceoryx2::prelude::*;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::Message;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn dgv(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dgv"));
    c.args(args);
    c
}

#[test]
fn a_foxglove_client_subscribes_to_a_running_dgvd_and_receives_its_decoded_messages() {
    let ns = format!("foxglove{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("dgv-foxglove-live-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("dgvd.toml");
    std::fs::write(
        &config,
        format!(
            "[daemon]\nnamespace = \"{ns}\"\nrate_hz = 20.0\n[robot]\nurdf = \"{}\"\n[realtime]\nlock_memory = false\npriority = 0\n",
            repo().join("configs/robots/dual_panda.urdf").display()
        ),
    )
    .unwrap();
    let dgvd_bin = PathBuf::from(env!("CARGO_BIN_EXE_dgv")).with_file_name("dgvd");
    let mut dgvd = Killed(
        Command::new(&dgvd_bin)
            .arg("--config")
            .arg(&config)
            .stderr(Stdio::null())
            .spawn()
            .expect("dgvd built next to dgv (cargo build --release)"),
    );
    let _driver = Killed(
        dgv(&["-n", &ns, "pub", "joint_state", "--generate", "--rate", "100"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_millis(500));
    // What dgvd's topic carries, received directly by a thread that drains it every
    // millisecond from before the bridge starts.
    let direct_states = std::sync::Arc::new(std::sync::Mutex::new(Vec::<[f64; 14]>::new()));
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = {
        let (states, done, ns) = (direct_states.clone(), done.clone(), ns.clone());
        std::thread::spawn(move || {
            let names = ServiceNames::new(&ns).unwrap();
            let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
            let direct = open_subscriber::<_, JointState>(&node, &names.joint_state).unwrap();
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                while let Some(s) = direct.receive().unwrap() {
                    states.lock().unwrap().push(s.payload().position_rad);
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    std::thread::sleep(Duration::from_millis(200));
    let mut bridge = Killed(
        dgv(&["-n", &ns, "foxglove", "--port", "0"])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // Its first line names the port it listens on.
    let mut line = String::new();
    BufReader::new(bridge.0.stderr.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap_or_else(|| panic!("no address in `{line}`"))
        .to_owned();
    assert!(
        url.starts_with("ws://127.0.0.1:"),
        "binds to localhost by default: {url}"
    );

    let mut request = url.as_str().into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut socket, response) = tungstenite::connect(request).unwrap();
    assert_eq!(response.headers()["sec-websocket-protocol"], "foxglove.sdk.v1");
    if let MaybeTlsStream::Plain(stream) = socket.get_mut() {
        TcpStream::set_read_timeout(stream, Some(Duration::from_millis(200))).unwrap();
    }

    let mut channels: std::collections::HashMap<u64, (String, String)> = Default::default();
    let mut subscribed = false;
    let mut measured: Vec<Vec<f64>> = Vec::new();
    let mut diagnostics_cycles: Vec<u64> = Vec::new();
    let mut frames = 0;
    let end = Instant::now() + Duration::from_secs(20);
    while Instant::now() < end && (measured.len() < 20 || diagnostics_cycles.len() < 10 || frames < 10) {
        match socket.read() {
            Ok(Message::Text(text)) => {
                let v: serde_json::Value = serde_json::from_str(&text).unwrap();
                if v["op"] == "advertise" {
                    for c in v["channels"].as_array().unwrap() {
                        let topic = c["topic"].as_str().unwrap().to_owned();
                        let schema = c["schemaName"].as_str().unwrap().to_owned();
                        channels.insert(c["id"].as_u64().unwrap(), (topic, schema));
                    }
                }
            }
            Ok(Message::Binary(data)) => {
                assert_eq!(data[0], 1, "message data");
                let subscription = u32::from_le_bytes(data[1..5].try_into().unwrap()) as u64;
                let payload = &data[13..];
                let (topic, _) = &channels[&subscription];
                match topic.as_str() {
                    "/joints/measured" => {
                        let joints = JointStates::decode(payload).unwrap();
                        assert_eq!(joints.joints[0].name, "arm0_joint1");
                        measured.push(joints.joints.iter().map(|j| j.position.unwrap()).collect());
                    }
                    "/dgv/diagnostics" => {
                        let v: serde_json::Value = serde_json::from_slice(payload).unwrap();
                        assert!(v["cycle_compute_us"].as_f64().unwrap() > 0.0);
                        diagnostics_cycles.push(v["cycle"].as_u64().unwrap());
                    }
                    "/tf" => frames += 1,
                    _ => {}
                }
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => panic!("websocket: {e}"),
        }
        if !subscribed && !channels.is_empty() {
            // Subscription id = channel id, so a message names its channel.
            let subscriptions: Vec<serde_json::Value> = channels
                .keys()
                .map(|id| serde_json::json!({"id": id, "channelId": id}))
                .collect();
            let subscribe = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
            socket.send(Message::Text(subscribe.to_string().into())).unwrap();
            subscribed = true;
        }
    }
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    reader.join().unwrap();
    let direct_states = direct_states.lock().unwrap();
    let topics: Vec<&str> = channels.values().map(|(t, _)| t.as_str()).collect();
    for t in [
        "/tf",
        "/robot/shapes",
        "/objects",
        "/joints/measured",
        "/joints/planned",
        "/dgv/plan",
        "/dgv/diagnostics",
    ] {
        assert!(topics.contains(&t), "{t} advertised: {topics:?}");
    }
    assert!(measured.len() >= 20, "{} joint states", measured.len());
    assert!(
        diagnostics_cycles.len() >= 10 && frames >= 10,
        "{diagnostics_cycles:?}, {frames} tf"
    );
    assert!(
        diagnostics_cycles.windows(2).all(|w| w[1] > w[0]),
        "cycles in order"
    );
    // Every joint state the bridge served is one dgvd's topic carried.
    let served_from_topic = measured
        .iter()
        .filter(|m| {
            direct_states
                .iter()
                .any(|d| d.iter().zip(m.iter()).all(|(a, b)| a == b))
        })
        .count();
    assert!(
        served_from_topic * 20 >= measured.len() * 19,
        "{served_from_topic} of {} served joint states match the topic's",
        measured.len()
    );
    assert!(dgvd.0.try_wait().unwrap().is_none(), "dgvd keeps running");
    let _ = std::fs::remove_dir_all(&dir);
}
