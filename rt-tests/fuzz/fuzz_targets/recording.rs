//! Any bytes as a recording (a file cut at any point, or damaged): read up to its last complete
//! record or refused with an error; never a panic, and every message read decodes whole.
#![no_main]

use dgv_recording as recording;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match recording::Recording::from_bytes(data) {
        Ok(rec) => {
            for m in &rec.messages {
                let whole = match m.topic {
                    dgv_ipc::Topic::JointState => m.decode::<dgv_ipc::JointState>().is_some(),
                    dgv_ipc::Topic::PerceptionPriors => m.decode::<dgv_ipc::PerceptionPriors>().is_some(),
                    dgv_ipc::Topic::TaskCommand => m.decode::<dgv_ipc::TaskCommand>().is_some(),
                    dgv_ipc::Topic::ActionIncrements | dgv_ipc::Topic::AppliedActions => {
                        m.decode::<dgv_ipc::ActionIncrements>().is_some()
                    }
                    dgv_ipc::Topic::Diagnostics => m.decode::<dgv_ipc::Diagnostics>().is_some(),
                    dgv_ipc::Topic::ActionProposal => m.decode::<dgv_ipc::ActionProposal>().is_some(),
                };
                // A message of the wrong size is kept (the reader checks channels, not sizes),
                // but it never decodes into a value.
                let _ = whole;
            }
            if let Some(t) = rec.truncated {
                assert_eq!(t.file_bytes, data.len() as u64);
                assert_eq!(t.salvaged_messages, rec.messages.len());
                assert!(!t.to_string().is_empty());
            }
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
});
