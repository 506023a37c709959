//! A minimal client of `dgv foxglove`: connects with Foxglove's WebSocket subprotocol,
//! subscribes to every advertised channel and prints how many messages (and bytes) each
//! delivered, the way the Foxglove app would load the bridge.
//!
//! ```sh
//! target/release/dgv foxglove --port 8765 &
//! cargo run --release -p dgv-tools --example foxglove_client -- ws://127.0.0.1:8765 10
//! ```

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let url = args.next().unwrap_or_else(|| "ws://127.0.0.1:8765".into());
    let seconds: f64 = args.next().map_or(Ok(10.0), |s| s.parse())?;
    let mut request = url.as_str().into_client_request()?;
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
    let (mut socket, _) = tungstenite::connect(request)?;
    if let MaybeTlsStream::Plain(stream) = socket.get_mut() {
        stream.set_read_timeout(Some(Duration::from_millis(100)))?;
    }
    let mut topics: BTreeMap<u64, String> = BTreeMap::new();
    let mut counts: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        match socket.read() {
            Ok(Message::Text(text)) => {
                let v: serde_json::Value = serde_json::from_str(&text)?;
                if v["op"] == "advertise" {
                    let mut subscriptions = Vec::new();
                    for c in v["channels"].as_array().into_iter().flatten() {
                        let id = c["id"].as_u64().ok_or("channel without id")?;
                        topics.insert(id, c["topic"].as_str().unwrap_or("?").to_owned());
                        subscriptions.push(serde_json::json!({"id": id, "channelId": id}));
                    }
                    let subscribe = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
                    socket.send(Message::Text(subscribe.to_string().into()))?;
                }
            }
            Ok(Message::Binary(data)) if data.len() >= 13 && data[0] == 1 => {
                let id = u32::from_le_bytes(data[1..5].try_into()?) as u64;
                let entry = counts
                    .entry(topics.get(&id).cloned().unwrap_or_default())
                    .or_default();
                entry.0 += 1;
                entry.1 += (data.len() - 13) as u64;
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(e.into()),
        }
    }
    for (topic, (n, bytes)) in &counts {
        println!("{topic}: {n} messages, {bytes} bytes");
    }
    Ok(())
}
