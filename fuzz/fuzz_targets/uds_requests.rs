//! The UDS server on hostile requests: any bytes, physical or functional,
//! at any time. It must never panic; every response is the request's
//! positive response (its SID + 0x40) or a negative one (0x7F, its SID, an
//! NRC), and fits the response buffer.
#![no_main]
use hev_ecu::uds::{Application, Nrc, Response, Server, Session};
use libfuzzer_sys::fuzz_target;

struct Stand([u8; 17], u8);

impl Application for Stand {
    fn read_did(&mut self, did: u16, _: Session, out: &mut Response) -> Result<(), Nrc> {
        match did {
            0xF190 => out.extend_from_slice(&self.0).map_err(|_| Nrc::ResponseTooLong),
            0xF1A0 => out.extend_from_slice(&[0; 300]).map_err(|_| Nrc::ResponseTooLong),
            _ => Err(Nrc::RequestOutOfRange),
        }
    }
    fn write_did(&mut self, did: u16, data: &[u8], _: Session, _: bool) -> Result<(), Nrc> {
        match (did, <[u8; 17]>::try_from(data)) {
            (0xF190, Ok(v)) => {
                self.0 = v;
                Ok(())
            }
            _ => Err(Nrc::RequestOutOfRange),
        }
    }
    fn dtcs_by_status(&mut self, mask: u8, out: Option<&mut Response>) -> Result<u16, Nrc> {
        if let Some(out) = out
            && mask & 0x09 != 0
        {
            out.extend_from_slice(&[0xC1, 0x00, 0x87, 0x09]).map_err(|_| Nrc::ResponseTooLong)?;
        }
        Ok(u16::from(mask & 0x09 != 0))
    }
    fn supported_dtcs(&mut self, out: &mut Response) -> Result<(), Nrc> {
        out.extend_from_slice(&[0xC1, 0x00, 0x87, 0x09]).map_err(|_| Nrc::ResponseTooLong)
    }
    fn dtc_snapshot(&mut self, dtc: u32, _: u8, out: &mut Response) -> Result<(), Nrc> {
        if dtc != 0xC10087 {
            return Err(Nrc::RequestOutOfRange);
        }
        out.extend_from_slice(&[0xC1, 0x00, 0x87, 0x09, 0x01, 0x00]).map_err(|_| Nrc::ResponseTooLong)
    }
    fn dtc_extended_data(&mut self, dtc: u32, record: u8, out: &mut Response) -> Result<(), Nrc> {
        self.dtc_snapshot(dtc, record, out)
    }
    fn clear_dtcs(&mut self, group: u32) -> Result<(), Nrc> {
        if group == 0xFF_FFFF || group == 0xC10087 { Ok(()) } else { Err(Nrc::RequestOutOfRange) }
    }
    fn failed_attempts(&self) -> u8 {
        self.1
    }
    fn set_failed_attempts(&mut self, n: u8) {
        self.1 = n;
    }
    fn routine(&mut self, _: u8, rid: u16, _: &[u8], out: &mut Response) -> Result<(), Nrc> {
        if rid != 0x0201 {
            return Err(Nrc::RequestOutOfRange);
        }
        out.push(0).map_err(|_| Nrc::ResponseTooLong)
    }
}

fuzz_target!(|input: &[u8]| {
    let (mut server, mut app, mut out) = (Server::new(), Stand([b'0'; 17], 0), Response::new());
    let mut now = 0u32;
    for req in input.split(|b| *b == 0xFF) {
        let Some((&head, req)) = req.split_first() else { continue };
        now = now.wrapping_add(u32::from(head) * 40);
        let _ = server.check_s3(now);
        let _ = server.handle(now, req, head & 1 != 0, &mut app, &mut out);
        if let (Some(&sid), Some(&first)) = (req.first(), out.first()) {
            assert!(first == sid.wrapping_add(0x40) || (first == 0x7F && out.get(1) == Some(&sid) && out.len() == 3));
        }
    }
});
